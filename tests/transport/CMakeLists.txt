add_subdirectory(igtl)
add_subdirectory(ros2)
