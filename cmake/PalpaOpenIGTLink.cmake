# The OpenIGTLink library (Debian libopenigtlink-dev 1.11), the independent
# peer of the interop tests and the benchmark (palpa's own code does not link
# it). Debian installs only an old-style config file,
# /usr/lib/openigtlink/OpenIGTLinkConfig.cmake, found by find_package's
# <prefix>/lib/<name>*/ search; it sets OpenIGTLink_INCLUDE_DIRS,
# OpenIGTLink_LIBRARY_DIRS and OpenIGTLink_LIBRARIES (a bare name), no
# target. This wraps them in the interface target palpa_openigtlink, with the
# headers as SYSTEM (they do not build warning-free under palpa's flags).
if(NOT TARGET palpa_openigtlink)
  find_package(OpenIGTLink REQUIRED CONFIG)
  find_library(PALPA_OPENIGTLINK_LIBRARY NAMES ${OpenIGTLink_LIBRARIES} OpenIGTLink
    HINTS ${OpenIGTLink_LIBRARY_DIRS} REQUIRED)
  add_library(palpa_openigtlink INTERFACE)
  target_include_directories(palpa_openigtlink SYSTEM INTERFACE ${OpenIGTLink_INCLUDE_DIRS})
  target_link_libraries(palpa_openigtlink INTERFACE ${PALPA_OPENIGTLINK_LIBRARY} Threads::Threads)
  message(STATUS "OpenIGTLink ${OpenIGTLink_VERSION_MAJOR}.${OpenIGTLink_VERSION_MINOR}.${OpenIGTLink_VERSION_PATCH}: ${PALPA_OPENIGTLINK_LIBRARY}")
endif()
