# Finds the OpenCV module packages we install (libopencv-<module>-dev) without the
# libopencv-dev meta package, which alone ships OpenCVConfig.cmake but pulls in GUI
# toolkits. Defines imported targets opencv_<module> for each requested component.
find_path(OpenCVModules_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4)
set(OpenCVModules_FOUND TRUE)
foreach(module ${OpenCVModules_FIND_COMPONENTS})
  find_library(OpenCVModules_${module}_LIBRARY opencv_${module})
  if(NOT OpenCVModules_${module}_LIBRARY OR NOT OpenCVModules_INCLUDE_DIR)
    set(OpenCVModules_FOUND FALSE)
    message(FATAL_ERROR "OpenCV module '${module}' not found: install libopencv-${module}-dev")
  endif()
  if(NOT TARGET opencv_${module})
    add_library(opencv_${module} UNKNOWN IMPORTED)
    set_target_properties(opencv_${module} PROPERTIES
      IMPORTED_LOCATION "${OpenCVModules_${module}_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${OpenCVModules_INCLUDE_DIR}")
  endif()
endforeach()
