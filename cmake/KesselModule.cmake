# kessel_module(<name> DEPS <targets...>): one static library per src/ module,
# built from every .cpp in the module's folder.
function(kessel_module name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  if(sources)
    add_library(kessel_${name} STATIC ${sources})
    target_link_libraries(kessel_${name} PUBLIC kessel_options ${ARG_DEPS})
  else()
    add_library(kessel_${name} INTERFACE)
    target_link_libraries(kessel_${name} INTERFACE kessel_options ${ARG_DEPS})
  endif()
endfunction()

# kessel_test_module(<name> DEPS <targets...>): one doctest executable per
# tests/ folder; every TEST_CASE is discovered as its own CTest test.
function(kessel_test_module name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  if(NOT sources)
    return()
  endif()
  add_executable(test_${name} ${sources} ${PROJECT_SOURCE_DIR}/tests/doctest_main.cpp)
  target_link_libraries(test_${name} PRIVATE kessel_options doctest::doctest ${ARG_DEPS})
  target_compile_definitions(test_${name} PRIVATE
    KESSEL_TEST_DATA="${PROJECT_SOURCE_DIR}/tests/data"
    KESSEL_SHARED_CASES="${PROJECT_SOURCE_DIR}/../shared/cases"
    KESSEL_BINARY="$<TARGET_FILE:kessel>")
  add_dependencies(test_${name} kessel)
  doctest_discover_tests(test_${name} TEST_PREFIX "${name}: "
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
endfunction()
