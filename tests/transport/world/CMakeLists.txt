# `palpa world`'s station against the independent peers (Fast DDS,
# libOpenIGTLink) and palpa's own ros2/igtl backends (loopback).
palpa_add_test(test_world_station SOURCES test_world_station.cpp
  DEPS palpa::world_station palpa_fastdds_peer palpa_igtl_peer palpa_test_support)
target_include_directories(test_world_station PRIVATE ${PROJECT_SOURCE_DIR}/tests/transport/ros2)
# The live modulus stage in `palpa run` on palpa's ros2/igtl backends driving the station.
palpa_add_test(test_run_modulus SOURCES test_run_modulus.cpp DEPS palpa::world_station)
