# kessel on several ranks: built only with MPI (KESSEL_WITH_MPI). Each test launches mpirun with
# 2 ranks on this machine's cores (--oversubscribe, --allow-run-as-root for CI's root). In the
# sanitizer tree LeakSanitizer is off for them: Open MPI's plugins leave their allocations at
# exit and are unloaded before the report, so their frames cannot be suppressed by name; every
# other check stays on, and kessel's own code is leak-checked by the tests without ranks.
if(KESSEL_WITH_MPI)
  set(mpi_env "ASAN_OPTIONS=detect_leaks=0")
  add_executable(test_dist test_ranks.cpp ${PROJECT_SOURCE_DIR}/tests/doctest_main.cpp)
  target_link_libraries(test_dist PRIVATE kessel_options doctest::doctest kessel_io kessel_app)
  target_compile_definitions(test_dist PRIVATE
    KESSEL_TEST_DATA="${PROJECT_SOURCE_DIR}/tests/data"
    KESSEL_SHARED_CASES="${PROJECT_SOURCE_DIR}/../shared/cases"
    KESSEL_BINARY="$<TARGET_FILE:kessel>" KESSEL_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  add_dependencies(test_dist kessel)
  doctest_discover_tests(test_dist TEST_PREFIX "dist: " WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
    PROPERTIES LABELS mpi ENVIRONMENT "${mpi_env}")

  add_executable(ranks_check ranks_check.cpp)
  target_link_libraries(ranks_check PRIVATE kessel_options kessel_dist)
  set(name "dist: batches on 2 ranks equal rank 0's alone")
  add_test(NAME ${name} COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe --allow-run-as-root -n 2
    $<TARGET_FILE:ranks_check>)
  set_tests_properties(${name} PROPERTIES LABELS mpi TIMEOUT 120 ENVIRONMENT "${mpi_env}")
endif()
