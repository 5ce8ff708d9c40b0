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
# tests/ folder; every TEST_CASE is discovered as its own CTest test. The
# folder's slow/ subfolder, if any, becomes a second executable test_<name>_slow
# whose tests are named "<name> slow: …" and labelled `slow` (the sanitizer tree
# skips them with ctest -LE slow).
function(kessel_test_module name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  file(GLOB_RECURSE slow_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/slow/*.cpp)
  if(slow_sources)
    list(REMOVE_ITEM sources ${slow_sources})
    kessel_test_executable(test_${name}_slow "${name} slow: " "${slow_sources}" "${ARG_DEPS}" slow)
  endif()
  if(sources)
    kessel_test_executable(test_${name} "${name}: " "${sources}" "${ARG_DEPS}" "")
  endif()
endfunction()

# One doctest executable from <sources>, its tests discovered with <prefix> and,
# if <labels> is not empty, given those CTest labels.
function(kessel_test_executable target prefix sources deps labels)
  add_executable(${target} ${sources} ${PROJECT_SOURCE_DIR}/tests/doctest_main.cpp)
  target_link_libraries(${target} PRIVATE kessel_options doctest::doctest ${deps})
  target_compile_definitions(${target} PRIVATE
    KESSEL_TEST_DATA="${PROJECT_SOURCE_DIR}/tests/data"
    KESSEL_SHARED_CASES="${PROJECT_SOURCE_DIR}/../shared/cases"
    KESSEL_BINARY="$<TARGET_FILE:kessel>")
  add_dependencies(${target} kessel)
  set(properties "")
  if(labels)
    set(properties PROPERTIES LABELS ${labels})
  endif()
  doctest_discover_tests(${target} TEST_PREFIX "${prefix}"
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} ${properties})
endfunction()
