# ROS 2 (DDS) transport: wire layer, interop with an independent Fast DDS
# peer (Debian libfastrtps-dev 2.9, libfastcdr-dev), and the ros2 backends.
# Each test uses its own DDS domain id (its own ports), so ctest may run them
# in parallel without cross-talk; all traffic is on 127.0.0.1, multicast off.
find_package(fastrtps REQUIRED)
find_package(fastcdr REQUIRED)
add_library(palpa_fastdds_peer STATIC fastdds_peer.cpp)
target_link_libraries(palpa_fastdds_peer PUBLIC fastrtps fastcdr)
target_include_directories(palpa_fastdds_peer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

palpa_add_test(test_ros2_wire SOURCES test_ros2_wire.cpp DEPS palpa::transport_ros2)
palpa_add_test(test_ros2_fastdds SOURCES test_ros2_fastdds.cpp DEPS palpa::transport_ros2 palpa_fastdds_peer)
palpa_add_test(test_ros2_images SOURCES test_ros2_images.cpp DEPS palpa::transport_ros2 palpa_fastdds_peer)
palpa_add_test(test_ros2_scanner SOURCES test_ros2_scanner.cpp DEPS palpa::transport_ros2 palpa_fastdds_peer
  palpa_test_support)
# The command writer stall (issue 14): Ros2StallStarved pins a SCHED_FIFO
# spinner on CPU 0 for up to 0.4 s (root), so these run alone (RUN_SERIAL).
add_executable(test_ros2_stall test_ros2_stall.cpp)
target_link_libraries(test_ros2_stall PRIVATE palpa::transport_ros2 GTest::gtest GTest::gtest_main)
target_compile_definitions(test_ros2_stall PRIVATE PALPA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
palpa_warnings(test_ros2_stall)
gtest_discover_tests(test_ros2_stall DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "realtime" RUN_SERIAL TRUE)
palpa_add_test(test_ros2_devices SOURCES test_ros2_devices.cpp
  DEPS palpa::transport_ros2 palpa_fastdds_peer palpa_test_support)
# The echo peer as a process of its own (bench/bench_ros2.cpp across network
# namespaces, scripts/ros2_netns_latency.sh).
add_executable(fastdds_echo fastdds_echo.cpp)
target_link_libraries(fastdds_echo PRIVATE palpa_fastdds_peer)
palpa_warnings(fastdds_echo)
# The independent client of `palpa world` as a process of its own
# (scripts/netns_stations.sh, across network namespaces).
add_executable(fastdds_world_probe fastdds_world_probe.cpp)
target_link_libraries(fastdds_world_probe PRIVATE palpa_fastdds_peer)
palpa_warnings(fastdds_world_probe)
