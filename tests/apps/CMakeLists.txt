palpa_add_test(palpa_cli_tests SOURCES test_cli.cpp test_calibrate.cpp test_sim_cli.cpp test_replay_cli.cpp DEPS Eigen3::Eigen nlohmann_json::nlohmann_json)
add_dependencies(palpa_cli_tests palpa)
