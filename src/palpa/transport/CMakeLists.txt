# Transports behind the hw:: interfaces (DESIGN.md, "backends"): each in its
# own folder and library, present only when its folder is.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/ros2/CMakeLists.txt)
  add_subdirectory(ros2)
endif()
