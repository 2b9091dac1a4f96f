# tests for io: MetaImage reader/writer
palpa_add_test(palpa_io_tests SOURCES metaimage_test.cpp plus_sequence_test.cpp DEPS palpa::io)
