# OpenIGTLink: the codec against hand-made bytes and the library's own
# messages; the scanner against a PLUS-like server and the server against a
# Slicer-like client, both built from libOpenIGTLink's classes (loopback).
include(PalpaOpenIGTLink)
add_library(palpa_igtl_peer STATIC igtl_peer.cpp)
target_link_libraries(palpa_igtl_peer PUBLIC palpa_openigtlink palpa::transport_igtl)
target_include_directories(palpa_igtl_peer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
palpa_warnings(palpa_igtl_peer)
palpa_add_test(test_igtl_wire SOURCES test_igtl_wire.cpp DEPS palpa_igtl_peer)
palpa_add_test(test_igtl_scanner SOURCES test_igtl_scanner.cpp DEPS palpa_igtl_peer palpa_test_support)
palpa_add_test(test_igtl_server SOURCES test_igtl_server.cpp DEPS palpa_igtl_peer palpa_test_support)
