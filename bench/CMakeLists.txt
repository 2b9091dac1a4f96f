# Google Benchmark executables; run with --benchmark_format=json.
function(palpa_add_bench name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark benchmark::benchmark_main)
  palpa_warnings(${name})
endfunction()

palpa_add_bench(bench_control SOURCES bench_control.cpp DEPS palpa::control)
palpa_add_bench(bench_haptics SOURCES bench_haptics.cpp DEPS palpa::haptics)
if(TARGET palpa_elasto_synthetic)
  palpa_add_bench(bench_elasto SOURCES bench_elasto.cpp DEPS palpa::elasto palpa_elasto_synthetic)
endif()
palpa_add_bench(bench_sim SOURCES bench_sim.cpp DEPS palpa::sim)
palpa_add_bench(bench_mechanics SOURCES bench_mechanics.cpp DEPS palpa::mechanics)
# Not a Google Benchmark: RSS of a long run through the streaming recorder.
add_executable(recorder_soak recorder_soak.cpp)
target_link_libraries(recorder_soak PRIVATE palpa::runtime fmt::fmt)
palpa_warnings(recorder_soak)
target_compile_definitions(bench_sim PRIVATE PALPA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# OpenIGTLink RF stream (PLUS-like libOpenIGTLink sender -> IgtlScanner) and
# IgtlServer::publish(); the peer helpers are the interop tests' own.
if(TARGET palpa_transport_igtl)
  include(PalpaOpenIGTLink)
  palpa_add_bench(bench_igtl SOURCES bench_igtl.cpp ${PROJECT_SOURCE_DIR}/tests/transport/igtl/igtl_peer.cpp
    DEPS palpa::transport_igtl palpa_openigtlink)
  target_include_directories(bench_igtl PRIVATE ${PROJECT_SOURCE_DIR}/tests/transport/igtl)
endif()
