palpa_add_test(palpa_console_tests SOURCES test_protocol.cpp test_server.cpp DEPS palpa::console)
