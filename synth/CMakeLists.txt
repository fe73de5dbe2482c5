# synth/: the ray caster of synthetic scenes, whose ground truth is exact by
# construction, the scene and trajectory shared by every generator, and the
# generators that write each dataset's native layout from it.
panconvert_add_library(panconvert_synth
  SRCS
    ray_caster.h ray_caster.cc
    synth_scene.h synth_scene.cc
    synthetic_check.h synthetic_check.cc
  PUBLIC_LINK_LIBS
    panconvert_formats panconvert_core opencv_imgcodecs
)
# The ray caster renders the synthetic scenes that the tests check conversions
# against; under the sanitizers at -O1 it was two thirds of the converter tests'
# time (Eigen's 3-vector products left as calls, each access checked). It reads
# no input from outside, so the sanitizer build compiles it uninstrumented and
# optimised; the GCC build tests it as it is (ray_caster_test).
# One generator per dataset (or family of datasets sharing a layout).
set(PANCONVERT_SYNTH_GENERATORS
  eth3d
  sceneflow
  tartanair)
foreach(name ${PANCONVERT_SYNTH_GENERATORS})
  target_sources(panconvert_synth PRIVATE ${name}.h ${name}.cc)
endforeach()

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
