# Fuzz regressions (owned by the fuzzing work, tests/fuzz): every input a fuzzer crashed on,
# replayed through the same entry points in every build, fuzzing or not.
include(${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_targets.cmake)
dplan_add_test(fuzz_regressions_test SOURCES unit/io/fuzz_regressions_test.cpp
               LIBS dplan_fuzz_targets)
target_compile_definitions(fuzz_regressions_test PRIVATE
  DPLAN_FUZZ_REGRESSIONS_DIR="${PROJECT_SOURCE_DIR}/tests/fuzz/regressions")
