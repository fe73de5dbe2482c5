# converters/: dataset readers (native layout -> samples), their registry, and the
# synthetic scene renderer (ray caster) that the synth generators and tests use.
panconvert_add_library(panconvert_converters
  SRCS
    dataset_registry.h dataset_registry.cc
    ray_caster.h ray_caster.cc
    synthetic_check.h synthetic_check.cc
  PUBLIC_LINK_LIBS
    panconvert_formats panconvert_core
)

if(PANCONVERT_TESTS)
  foreach(name dataset_registry ray_caster synthetic_check)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_converters)
  endforeach()
endif()
include(shards.cmake)
