if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/igtl/CMakeLists.txt)
  add_subdirectory(igtl)
endif()
