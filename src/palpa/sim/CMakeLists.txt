# Simulated world: devices (robot, haptic, force sensor) and, for issue 3,
# the phantom, its section under the probe (on palpa::mechanics) and the RF synthesis.
palpa_add_library(sim
  SOURCES simulated_robot.cpp simulated_haptic.cpp simulated_force_sensor.cpp
          phantom.cpp scenario.cpp contact.cpp rf.cpp scanner.cpp
  DEPS palpa::util palpa::mechanics palpa::elasto palpa::hw palpa::kinematics palpa::geometry palpa::io Eigen3::Eigen yaml-cpp fmt::fmt)
# The per-scatterer loop of rf.cpp vectorises only without errno on sqrt and
# without FP-trap semantics on float->int conversions (no traps are enabled).
set_source_files_properties(rf.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
# ThreadSanitizer: rf.cpp has target_clones, see src/palpa/elasto/CMakeLists.txt.
if(PALPA_SANITIZE MATCHES "thread")
  set_property(SOURCE rf.cpp APPEND PROPERTY COMPILE_OPTIONS --param=tsan-instrument-func-entry-exit=0)
endif()
