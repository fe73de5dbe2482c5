# corpus/: building the training corpus from a recipe: recipe parsing and
# checks, stereo augmentation, the corpus build and its Slurm workers.
panconvert_add_library(panconvert_corpus
  SRCS
    recipe.h recipe.cc
    recipe_check.h recipe_check.cc
    stereo_augmentation.h stereo_augmentation.cc
    corpus_build.h corpus_build.cc
  PUBLIC_LINK_LIBS
    panconvert_readers panconvert_pipeline panconvert_formats panconvert_core
)

if(PANCONVERT_TESTS)
  foreach(name recipe recipe_check stereo_augmentation corpus_build)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_corpus panconvert_evaluate)
  endforeach()
endif()

if(PANCONVERT_FUZZERS)
  add_subdirectory(fuzz)
endif()
