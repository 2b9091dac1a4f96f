palpa_add_test(palpa_runtime_tests SOURCES test_control_demo.cpp test_mode_machine.cpp test_supervisor.cpp test_faults.cpp
  test_session_metrics.cpp test_report.cpp
  DEPS palpa::runtime palpa_test_support)
