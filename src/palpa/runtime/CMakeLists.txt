palpa_add_library(runtime SOURCES telemetry.cpp control_demo.cpp mode_machine.cpp supervisor.cpp faults.cpp control_loop.cpp
  imaging.cpp sim_world.cpp startup_calibration.cpp recorder.cpp realtime.cpp paced_ticker.cpp rf_recorder.cpp
  product_setup.cpp product_timeline.cpp product_session.cpp session_config.cpp modulus_setup.cpp modulus_stage.cpp modulus_report.cpp session.cpp session_metrics.cpp report.cpp
  DEPS palpa::util palpa::mechanics palpa::control palpa::hw palpa::sim palpa::elasto palpa::haptics palpa::kinematics palpa::io fmt::fmt nlohmann_json::nlohmann_json Threads::Threads)
# `palpa world`: the simulated world as a station on ROS 2 topics and a
# PLUS-like OpenIGTLink server (its own library: the product runtime does not
# depend on the transports).
palpa_add_library(world_station SOURCES world_station.cpp
  DEPS palpa::runtime palpa::transport_ros2 palpa::transport_igtl fmt::fmt)
