# readers/: the reader framework (reader.h), the registry of datasets
# (registry.cc) and one reader per dataset (native layout -> samples).
panconvert_add_library(panconvert_readers
  SRCS
    registry.h registry.cc
    reader.h reader.cc
    planning_rejects.h planning_rejects.cc
    posed_conversion.h posed_conversion.cc
    middlebury_style.h middlebury_style.cc
  PUBLIC_LINK_LIBS
    panconvert_pipeline panconvert_synth panconvert_formats panconvert_core
    opencv_imgcodecs
)
target_compile_definitions(panconvert_readers PRIVATE
  PANCONVERT_CONVERTER_VERSION="panconvert ${PROJECT_VERSION}")
# CVO ships as an LMDB database: read natively through liblmdb (Debian liblmdb-dev).
find_path(LMDB_INCLUDE_DIR lmdb.h REQUIRED)
find_library(LMDB_LIBRARY lmdb REQUIRED)
target_include_directories(panconvert_readers PRIVATE ${LMDB_INCLUDE_DIR})
target_link_libraries(panconvert_readers PRIVATE ${LMDB_LIBRARY})
# dynamic_replica_test reads and writes frame_annotations_<split>.jgz through
# zlib's gz* API, a route independent of formats/dynamic_replica_annotations
# (Debian zlib1g-dev).
find_package(ZLIB REQUIRED)
target_link_libraries(panconvert_readers PRIVATE ZLIB::ZLIB)

# One reader + test per dataset (the registry lists them in registry.cc).
set(PANCONVERT_DATASET_READERS
  flyingchairs sceneflow tartanair vkitti2 crestereo fallingthings hypersim megadepth
  autoflow dynamic_replica kubric cvo sintel kitti middlebury2014 eth3d spring booster)
foreach(name ${PANCONVERT_DATASET_READERS})
  target_sources(panconvert_readers PRIVATE ${name}.h ${name}.cc)
endforeach()
# Hypersim's trajectories and pair selection, beside its reader.
target_sources(panconvert_readers PRIVATE
  hypersim_trajectories.h hypersim_trajectories.cc)
# Kubric's metadata.json camera, its data_ranges.json (flow unit, legacy
# renders), the pair both forms plan and the TFDS form's samples, beside its
# reader.
target_sources(panconvert_readers PRIVATE
  kubric_camera.h kubric_camera.cc
  kubric_data_ranges.h kubric_data_ranges.cc
  kubric_pair.h kubric_pair.cc
  kubric_tfds_samples.h kubric_tfds_samples.cc)
# MegaDepth's scenes from their COLMAP models, its pair selection and its
# scene-info indices (LoFTR), beside its reader.
target_sources(panconvert_readers PRIVATE
  megadepth_model.h megadepth_model.cc
  megadepth_pairs.h megadepth_pairs.cc
  megadepth_scene_info.h megadepth_scene_info.cc)
# Kubric's TFDS form (TFRecord shards of tf.train.Example), beside its reader.
target_sources(panconvert_readers PRIVATE kubric_tfds.h kubric_tfds.cc)
# The SceneFlow layout shared by its two readers, their entries and the
# posed samples.
target_sources(panconvert_readers PRIVATE sceneflow_layout.h sceneflow_layout.cc
  sceneflow_entry.h sceneflow_posed.h sceneflow_posed.cc)

if(PANCONVERT_TESTS)
  foreach(name registry reader planning_rejects reader_conformance
               ${PANCONVERT_DATASET_READERS})
    # Tests also validate the converted shards by warping (evaluate/).
    panconvert_add_test(${name}_test SRCS ${name}_test.cc
                        LINK_LIBS panconvert_readers panconvert_evaluate)
  endforeach()
  # Tests split by concept: the posed readers' shared reprojection
  # (posed_conversion), and beside their dataset's test: SceneFlow's posed
  # samples (sceneflow_test_util.h holds the synthetic trees both use),
  # Hypersim's checks on the shipped real sample, Kubric's flow units and TFDS
  # form (kubric_test_util.h: the synthetic videos), MegaDepth's scenes, pairs
  # and index (megadepth_test_util.h: the synthetic scenes).
  foreach(name posed_conversion sceneflow_posed hypersim_realdata
               megadepth_scene_info
               kubric_data_ranges kubric_tfds_samples megadepth_model
               megadepth_pairs)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc
                        LINK_LIBS panconvert_readers panconvert_evaluate)
  endforeach()
endif()
