# Shards (DESIGN.md §3, docs/shards.md): ustar tar, sample members, shard
# reading/verification and the HDF5 shard variant. Included from
# formats/CMakeLists.txt.
target_sources(panconvert_formats PRIVATE
  tar.h tar.cc
  shard_sample.h shard_sample.cc
  shard_reader.h shard_reader.cc
  hdf5_shard.h hdf5_shard.cc
)

if(PANCONVERT_TESTS)
  foreach(name tar shard_sample shard_reader hdf5_shard)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_formats)
  endforeach()
endif()
