# dplan_fuzz_targets: the fuzz entry points (fuzz_targets.cpp), for the libFuzzer targets in
# this folder and for the regression test in tests/unit/io (which builds without DPLAN_FUZZ).
if(NOT TARGET dplan_fuzz_targets)
  # The two config parsers need no libtorch: compiled in here, so that fuzz builds (which skip
  # the libtorch modules) fuzz them too.
  add_library(dplan_fuzz_targets STATIC ${CMAKE_CURRENT_LIST_DIR}/fuzz_targets.cpp
              ${PROJECT_SOURCE_DIR}/src/train/config.cpp ${PROJECT_SOURCE_DIR}/src/model/config.cpp)
  target_include_directories(dplan_fuzz_targets PUBLIC ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(dplan_fuzz_targets PUBLIC dplan_io dplan_scenario
                        PRIVATE dplan_nuplan_fixture SQLite::SQLite3 dplan_warnings dplan_sanitizers)
endif()
