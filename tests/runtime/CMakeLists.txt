palpa_add_test(palpa_runtime_tests SOURCES test_control_demo.cpp test_mode_machine.cpp test_supervisor.cpp test_faults.cpp test_control_loop.cpp test_confidence.cpp
  test_session_config.cpp test_session_metrics.cpp test_report.cpp test_recorder.cpp test_realtime.cpp test_startup_calibration.cpp test_fixed_histogram.cpp
  DEPS palpa::runtime palpa_test_support palpa_elasto_synthetic)
# The closed-loop integration run (a 16 s shortened paper scenario).
palpa_add_test(palpa_session_tests SOURCES test_session.cpp DEPS palpa::runtime nlohmann_json::nlohmann_json)
target_include_directories(palpa_session_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/apps)
# Each fault injected through the closed loop (one short session per fault).
palpa_add_test(palpa_fault_tests SOURCES test_session_faults.cpp DEPS palpa::runtime)
target_include_directories(palpa_fault_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/apps)
# The runtime's multi-threaded tests, in their own target so scripts/tsan.sh
# builds and runs just these under ThreadSanitizer.
palpa_add_test(palpa_threads_tests SOURCES test_stage_worker.cpp test_force_history.cpp test_modulus_stage.cpp test_session_threads.cpp test_recorder_threads.cpp test_rf_part_split.cpp test_paced_ticker.cpp DEPS palpa::runtime)
# Issue 15's haptic bar: the live modulus map in a shortened paper run.
palpa_add_test(palpa_session_modulus_tests SOURCES test_session_modulus.cpp DEPS palpa::runtime)
