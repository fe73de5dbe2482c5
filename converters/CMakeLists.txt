# converters/: dataset readers (native layout -> samples), their registry, and the
# synthetic scene renderer (ray caster) that the synth generators and tests use.
panconvert_add_library(panconvert_converters
  SRCS
    dataset_registry.h dataset_registry.cc
    dataset_reader.h dataset_reader.cc
    decoded_map_cache.h decoded_map_cache.cc
    ray_caster.h ray_caster.cc
    synth_scene.h synth_scene.cc
    synthetic_check.h synthetic_check.cc
    recipe.h recipe.cc
    stereo_augmentation.h stereo_augmentation.cc
    corpus_build.h corpus_build.cc
    recipe_check.h recipe_check.cc
  PUBLIC_LINK_LIBS
    panconvert_formats panconvert_core opencv_imgcodecs
)
target_compile_definitions(panconvert_converters PRIVATE
  PANCONVERT_CONVERTER_VERSION="panconvert ${PROJECT_VERSION}")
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

# One reader + synthetic generator per dataset (the list the registry attaches
# in dataset_registry.cc); each has a test on its synthetic native layout.
set(PANCONVERT_DATASET_READERS
  flyingchairs sceneflow tartanair vkitti2 crestereo fallingthings hypersim megadepth
  autoflow dynamic_replica kubric cvo
  # evaluation sets (issue 10)
  sintel kitti middlebury2014 eth3d spring booster)
foreach(name ${PANCONVERT_DATASET_READERS})
  target_sources(panconvert_converters PRIVATE ${name}.h ${name}.cc)
endforeach()

if(PANCONVERT_TESTS)
  foreach(name dataset_registry dataset_reader decoded_map_cache ray_caster synthetic_check
               recipe stereo_augmentation corpus_build recipe_check
               planning_rejects reader_conformance)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_converters)
  endforeach()
  foreach(name ${PANCONVERT_DATASET_READERS})
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_converters)
  endforeach()
endif()
# CVO ships as an LMDB database: read natively through liblmdb (Debian liblmdb-dev).
find_path(LMDB_INCLUDE_DIR lmdb.h REQUIRED)
find_library(LMDB_LIBRARY lmdb REQUIRED)
target_include_directories(panconvert_converters PRIVATE ${LMDB_INCLUDE_DIR})
target_link_libraries(panconvert_converters PRIVATE ${LMDB_LIBRARY})
# Dynamic Replica's frame_annotations_<split>.jgz is gzip JSON: read through
# zlib (Debian zlib1g-dev).
find_package(ZLIB REQUIRED)
target_link_libraries(panconvert_converters PRIVATE ZLIB::ZLIB)
include(shards.cmake)
include(validation.cmake)
include(inference.cmake)
