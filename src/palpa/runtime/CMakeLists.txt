palpa_add_library(runtime SOURCES telemetry.cpp control_demo.cpp mode_machine.cpp supervisor.cpp faults.cpp
  session_config.cpp session.cpp recorder.cpp realtime.cpp rf_recorder.cpp session_metrics.cpp report.cpp
  DEPS palpa::util palpa::control palpa::hw palpa::sim palpa::elasto palpa::haptics palpa::kinematics palpa::io palpa::console fmt::fmt nlohmann_json::nlohmann_json Threads::Threads)
