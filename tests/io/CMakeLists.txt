kessel_test_module(io DEPS kessel_io kessel_app)
# The writers' kill test preloads kill_on_write into kessel.
add_library(kill_on_write MODULE ${PROJECT_SOURCE_DIR}/tests/support/kill_on_write.cpp)
target_link_libraries(kill_on_write PRIVATE kessel_warnings ${CMAKE_DL_LIBS})
add_dependencies(test_io kill_on_write)
target_compile_definitions(test_io PRIVATE KESSEL_KILL_ON_WRITE="$<TARGET_FILE:kill_on_write>")
