# RF frame and map types (image.hpp); MetaImage reader/writer (metaimage.hpp).
palpa_add_library(io SOURCES metaimage.cpp plus_sequence.cpp csv.cpp yaml_section.cpp DEPS yaml-cpp fmt::fmt Eigen3::Eigen)
