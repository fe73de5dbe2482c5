# Shard pipeline end to end (docs/shards.md): a test driver over a procedural
# source, and a Python test that checks thread/resume byte identity, kill -9
# recovery, corruption detection by verify, and reading with PyTorch + tarfile
# / h5py. Included from tests/CMakeLists.txt.
add_executable(shard_pipeline_tool shard_pipeline_tool.cc
               ${PROJECT_SOURCE_DIR}/tools/shard_commands.cc)
target_compile_options(shard_pipeline_tool PRIVATE ${PANCONVERT_WARNING_FLAGS})
panconvert_use_pch(shard_pipeline_tool)
target_link_libraries(shard_pipeline_tool PRIVATE panconvert_cli panconvert_pipeline panconvert_evaluate CLI11::CLI11
                                                  opencv_imgproc opencv_imgcodecs)

# Debian's python3 (with python3-numpy, python3-torch, python3-h5py), not a
# python3 earlier on PATH that lacks them.
find_program(PANCONVERT_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT PANCONVERT_SYSTEM_PYTHON)
  find_program(PANCONVERT_SYSTEM_PYTHON python3)
endif()
if(PANCONVERT_SYSTEM_PYTHON)
  add_test(NAME tests/shards_e2e
           COMMAND ${PANCONVERT_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/shards_e2e_test.py
                   --tool $<TARGET_FILE:shard_pipeline_tool>)
  set_tests_properties(tests/shards_e2e PROPERTIES TIMEOUT 900 LABELS "e2e")
endif()
