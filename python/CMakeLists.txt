# python/: the Python module panconvert (docs/python.md). The extension
# panconvert._core (pybind11) links every library of the build statically;
# the package around it is plain Python. The build tree's python/ folder is
# importable (PYTHONPATH=build/python); `cmake --install` puts the package
# under PANCONVERT_PYTHON_INSTALL_DIR.
pybind11_add_module(panconvert_python MODULE NO_EXTRAS
  module.cc bindings.h
  numpy_mat.h numpy_mat.cc
  sample_arrays.h sample_arrays.cc
  reader_bindings.cc
  geometry_bindings.cc
  shard_bindings.cc)
set(panconvert_python_package ${PROJECT_BINARY_DIR}/python/panconvert)
set_target_properties(panconvert_python PROPERTIES
  OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${panconvert_python_package}
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON)
target_compile_options(panconvert_python PRIVATE ${PANCONVERT_WARNING_FLAGS})
target_include_directories(panconvert_python PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(panconvert_python PRIVATE
  panconvert_readers panconvert_pipeline panconvert_formats panconvert_core
  TBB::tbb opencv_imgproc opencv_imgcodecs)

# The package's Python files beside the extension (copied at configure time;
# CMake re-runs when one changes).
set(PANCONVERT_PYTHON_FILES __init__.py _dataset.py _shards.py)
foreach(file ${PANCONVERT_PYTHON_FILES})
  configure_file(panconvert/${file} ${panconvert_python_package}/${file} COPYONLY)
endforeach()

# Relative to the install prefix: PREFIX/lib/python3.X/site-packages (add it
# to PYTHONPATH); an absolute path, e.g. the interpreter's own
#   python3 -c 'import sysconfig; print(sysconfig.get_path("platlib"))'
# installs there.
set(PANCONVERT_PYTHON_INSTALL_DIR
    "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages"
    CACHE STRING "Where cmake --install puts the panconvert Python package")
install(TARGETS panconvert_python
        LIBRARY DESTINATION ${PANCONVERT_PYTHON_INSTALL_DIR}/panconvert)
foreach(file ${PANCONVERT_PYTHON_FILES})
  install(FILES panconvert/${file} DESTINATION ${PANCONVERT_PYTHON_INSTALL_DIR}/panconvert)
endforeach()

if(PANCONVERT_TESTS)
  add_subdirectory(tests)
endif()
