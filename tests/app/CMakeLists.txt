kessel_test_module(app DEPS kessel_io kessel_app)
# For the lock tests: kessel run with this library preloaded sees flock() fail with ENOLCK.
add_library(flock_enolck MODULE ${PROJECT_SOURCE_DIR}/tests/support/flock_enolck.cpp)
add_dependencies(test_app flock_enolck)
target_compile_definitions(test_app PRIVATE KESSEL_FLOCK_ENOLCK="$<TARGET_FILE:flock_enolck>")
target_link_libraries(flock_enolck PRIVATE kessel_warnings)
