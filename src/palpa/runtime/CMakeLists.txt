palpa_add_library(runtime SOURCES telemetry.cpp control_demo.cpp mode_machine.cpp supervisor.cpp faults.cpp
  session_metrics.cpp report.cpp
  DEPS palpa::util palpa::control palpa::hw fmt::fmt nlohmann_json::nlohmann_json)
