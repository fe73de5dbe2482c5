# The corpus build as a Slurm job array on a real one-node cluster started by the
# test (tools/slurm/local_cluster.sh, docs/slurm.md): a 3-task array + the index
# step must give a corpus byte-identical to a single-process build. Needs
# Debian's slurm-wlm and munge (scripts/install_deps.sh with PANCONVERT_DEV_TOOLS=1);
# without them, or when the cluster cannot start, the test fails with the reason.
# Its own label: ctest -L slurm. RUN_SERIAL: it starts daemons and uses all CPUs.
# The script's own deadline (SLURM_TEST_TIMEOUT, 600 s from the cluster's start)
# ends it, and stops the cluster, before ctest's TIMEOUT would kill it.
find_program(PANCONVERT_BASH bash REQUIRED)
add_test(NAME tests/slurm_build
         COMMAND ${PANCONVERT_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/slurm_build_test.sh
                 $<TARGET_FILE:panconvert> ${PROJECT_SOURCE_DIR})
set_tests_properties(tests/slurm_build PROPERTIES LABELS "slurm" TIMEOUT 1200 RUN_SERIAL TRUE)
