# libFuzzer harnesses, one per parser (docs/fuzzing.md). Built only with
# -DPANCONVERT_FUZZERS=ON and clang; they link panconvert_formats_fuzz, the
# formats sources compiled again with coverage instrumentation.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PANCONVERT_FUZZERS needs clang (libFuzzer)")
endif()

panconvert_add_fuzz_library(panconvert_formats)

set(PANCONVERT_FUZZ_SECONDS 5 CACHE STRING "Seconds per harness in the ctest fuzz smoke run")

foreach(name archive camera_text colmap_model cvo_legacy dynamic_replica exr flo hdf5 hypersim_csv image
             json_metadata npy npz pfm pickle png16 sintel tar tf_example tfrecord)
  panconvert_add_fuzzer(${name} panconvert_formats)
endforeach()
