# nuPlan importer tests (owned by the nuPlan importer work).

# The schema-faithful log + map generator, shared by the test and the user tool.
# (A fuzz build, tests/fuzz, has made it already.)
if(NOT TARGET dplan_nuplan_fixture)
  add_library(dplan_nuplan_fixture STATIC support/nuplan_fixture.cpp)
  target_include_directories(dplan_nuplan_fixture PUBLIC ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(dplan_nuplan_fixture PRIVATE GDAL::GDAL SQLite::SQLite3 dplan_warnings
                        dplan_sanitizers)
endif()

dplan_add_test(nuplan_importer_test SOURCES unit/io/nuplan_importer_test.cpp
               LIBS dplan_io dplan_nuplan_fixture GDAL::GDAL SQLite::SQLite3)

# dplan_make_nuplan_fixture DIR: writes the fixture for users (and for `dplan import nuplan`).
add_executable(dplan_make_nuplan_fixture ${PROJECT_SOURCE_DIR}/tools/make_nuplan_fixture.cpp)
target_link_libraries(dplan_make_nuplan_fixture PRIVATE dplan_nuplan_fixture dplan_warnings dplan_sanitizers)
set_target_properties(dplan_make_nuplan_fixture PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
