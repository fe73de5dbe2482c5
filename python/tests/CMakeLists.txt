# The Python module's tests (pytest, Debian python3-pytest), one ctest per
# file so that ctest -j runs them side by side; the module from the build
# tree (PYTHONPATH), the binary for `synth` and the CLI conversions the
# module's samples are compared with.
foreach(name readers dataloader errors geometry shards install)
  add_test(NAME python/${name}
           COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                   ${CMAKE_CURRENT_SOURCE_DIR}/test_${name}.py)
  set_tests_properties(python/${name} PROPERTIES
    TIMEOUT 300 LABELS "e2e;python"
    ENVIRONMENT "PYTHONDONTWRITEBYTECODE=1;PYTHONPATH=${PROJECT_BINARY_DIR}/python;PANCONVERT=$<TARGET_FILE:panconvert>;PANCONVERT_BUILD_DIR=${PROJECT_BINARY_DIR};PANCONVERT_CMAKE=${CMAKE_COMMAND}")
endforeach()
# The registry comparison is the longest: ctest -j starts it first.
set_tests_properties(python/readers PROPERTIES COST 100)
