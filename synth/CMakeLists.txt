# synth/: the ray caster of synthetic scenes, whose ground truth is exact by
# construction, the scene and trajectory shared by every generator, and the
# generators that write each dataset's native layout from it.
panconvert_add_library(panconvert_synth
  SRCS
    ray_caster.h ray_caster.cc
    synth_scene.h synth_scene.cc
    dense_flow.h dense_flow.cc
    synthetic_check.h synthetic_check.cc
  PUBLIC_LINK_LIBS
    panconvert_formats panconvert_core opencv_imgcodecs
)

# One generator per dataset (or family of datasets sharing a layout).
set(PANCONVERT_SYNTH_GENERATORS
  autoflow booster crestereo cvo dynamic_replica eth3d fallingthings flyingchairs hypersim
  kitti kubric megadepth middlebury2014 sceneflow sintel spring tartanair vkitti2)
foreach(name ${PANCONVERT_SYNTH_GENERATORS})
  target_sources(panconvert_synth PRIVATE ${name}.h ${name}.cc)
endforeach()

# The CVO generator writes LMDB files through liblmdb (Debian liblmdb-dev).
find_path(LMDB_INCLUDE_DIR lmdb.h REQUIRED)
find_library(LMDB_LIBRARY lmdb REQUIRED)
target_include_directories(panconvert_synth PRIVATE ${LMDB_INCLUDE_DIR})
target_link_libraries(panconvert_synth PRIVATE ${LMDB_LIBRARY})

# The ray caster renders the synthetic scenes that the tests check conversions
# against; under the sanitizers at -O1 it was two thirds of the converter tests'
# time (Eigen's 3-vector products left as calls, each access checked). It reads
# no input from outside, so the sanitizer build compiles it uninstrumented and
# optimised; the GCC build tests it as it is (ray_caster_test).
if(PANCONVERT_SANITIZE)
  set_source_files_properties(ray_caster.cc PROPERTIES
    SKIP_PRECOMPILE_HEADERS ON
    COMPILE_OPTIONS "-O2;-fno-sanitize=address,undefined")
endif()

if(PANCONVERT_TESTS)
  foreach(name ray_caster synthetic_check)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_synth)
  endforeach()
endif()
