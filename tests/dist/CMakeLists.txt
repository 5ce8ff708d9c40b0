# kessel on several ranks: built only with MPI (KESSEL_WITH_MPI). Each test launches mpirun with
# 2 ranks on this machine's cores (--oversubscribe, --allow-run-as-root for CI's root).
if(KESSEL_WITH_MPI)
  kessel_test_executable(test_dist "dist: " "${CMAKE_CURRENT_SOURCE_DIR}/test_ranks.cpp" "kessel_io;kessel_app" mpi)
  target_compile_definitions(test_dist PRIVATE KESSEL_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  add_executable(ranks_check ranks_check.cpp)
  target_link_libraries(ranks_check PRIVATE kessel_options kessel_dist)
  add_test(NAME "dist: batches on 2 ranks equal rank 0's alone" COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe
    --allow-run-as-root -n 2 $<TARGET_FILE:ranks_check>)
  set_tests_properties("dist: batches on 2 ranks equal rank 0's alone" PROPERTIES LABELS mpi TIMEOUT 120)
endif()
