# libFuzzer targets for the readers of outside data (importers, .npz, scenario store); see
# README.md. Added by the top-level CMakeLists.txt with -DDPLAN_FUZZ=ON (clang), which also
# compiles every library with -fsanitize=fuzzer-no-link,address,undefined.

# The nuPlan fixture generator (tests/support) pairs each fuzzed nuPlan file with a valid other.
if(NOT TARGET dplan_nuplan_fixture)
  add_library(dplan_nuplan_fixture STATIC ${PROJECT_SOURCE_DIR}/tests/support/nuplan_fixture.cpp)
  target_include_directories(dplan_nuplan_fixture PUBLIC ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(dplan_nuplan_fixture PRIVATE GDAL::GDAL SQLite::SQLite3 dplan_warnings)
endif()

# The entry points, shared with tests/unit/io/fuzz_regressions_test.cpp.
include(${CMAKE_CURRENT_SOURCE_DIR}/fuzz_targets.cmake)

set(DPLAN_FUZZ_TARGETS womd_json scenarionet_json nuplan_db nuplan_map nuplan_sql npz npy codec store
                       store_sql config)
set(DPLAN_FUZZ_EXECUTABLES "")
foreach(name ${DPLAN_FUZZ_TARGETS})
  list(APPEND DPLAN_FUZZ_EXECUTABLES ${name}_fuzz)
  add_executable(${name}_fuzz ${name}_fuzz.cpp)
  target_link_libraries(${name}_fuzz PRIVATE dplan_fuzz_targets dplan_warnings)
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name}_fuzz PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endforeach()

# The checkpoint reader needs libtorch: its target exists when the fuzz build includes the model
# module (scripts/fuzz_configure.sh builds it with the sanitizers, linked to Debian's libtorch).
if(TARGET dplan_model)
  add_executable(checkpoint_fuzz checkpoint_fuzz.cpp)
  target_link_libraries(checkpoint_fuzz PRIVATE dplan_fuzz_targets dplan_model dplan_warnings)
  target_link_options(checkpoint_fuzz PRIVATE -fsanitize=fuzzer)
  add_executable(dplan_fuzz_checkpoint_seeds make_checkpoint_seeds.cpp)
  target_link_libraries(dplan_fuzz_checkpoint_seeds PRIVATE dplan_model dplan_warnings)
  set_target_properties(checkpoint_fuzz dplan_fuzz_checkpoint_seeds PROPERTIES
                        RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  list(APPEND DPLAN_FUZZ_EXECUTABLES checkpoint_fuzz dplan_fuzz_checkpoint_seeds)
endif()

add_executable(dplan_fuzz_seeds make_seeds.cpp)
target_link_libraries(dplan_fuzz_seeds PRIVATE dplan_io dplan_nuplan_fixture dplan_warnings)
set_target_properties(dplan_fuzz_seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
# `ninja dplan_fuzz` builds every fuzzer and the seed writer.
add_custom_target(dplan_fuzz DEPENDS dplan_fuzz_seeds ${DPLAN_FUZZ_EXECUTABLES})
