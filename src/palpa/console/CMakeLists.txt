find_package(Boost 1.74 REQUIRED)
palpa_add_library(console SOURCES protocol.cpp bridge.cpp server.cpp
  DEPS palpa::control fmt::fmt nlohmann_json::nlohmann_json Boost::boost Threads::Threads)
