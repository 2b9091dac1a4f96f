palpa_add_test(palpa_cli_tests SOURCES test_cli.cpp test_calibrate.cpp test_sim_cli.cpp test_replay_cli.cpp DEPS Eigen3::Eigen nlohmann_json::nlohmann_json)
add_dependencies(palpa_cli_tests palpa)
# `palpa sim --igtl` against libOpenIGTLink's own client (tests/transport/igtl/igtl_peer.hpp).
palpa_add_test(palpa_sim_igtl_tests SOURCES test_sim_igtl.cpp DEPS palpa_igtl_peer)
add_dependencies(palpa_sim_igtl_tests palpa)
