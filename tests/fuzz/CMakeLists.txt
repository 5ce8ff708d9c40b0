# Fuzz targets of kessel's file readers (harness.hpp). With KESSEL_FUZZ=ON (clang: libFuzzer,
# ASan, UBSan; scripts/fuzz.sh) each is a fuzzer; otherwise each replays its corpus under CTest.
foreach(target model checkpoint measurements)
  add_executable(fuzz_${target} fuzz_${target}.cpp $<$<NOT:$<BOOL:${KESSEL_FUZZ}>>:replay_main.cpp>)
  target_link_libraries(fuzz_${target} PRIVATE kessel_io kessel_options)
  if(KESSEL_FUZZ)
    target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined -fno-omit-frame-pointer)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  else()
    add_test(NAME "fuzz: ${target} corpus replays without a crash" COMMAND fuzz_${target}
             ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target})
    set_tests_properties("fuzz: ${target} corpus replays without a crash" PROPERTIES LABELS fuzz)
  endif()
endforeach()
