# Header-only helpers shared by every layer (no state, no dependencies):
# require.hpp (parameter checks), triple_buffer.hpp (lock-free latest value).
palpa_add_library(util)
