# Tests: GoogleTest executables registered through dplan_add_test(), labelled unit /
# integration / golden / slow. The README's test command runs all of them (see .ci/run).

add_library(dplan_test_support STATIC support/test_support.cpp)
target_include_directories(dplan_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dplan_test_support PUBLIC dplan_scenario GTest::gtest)

# core: progress line, atomic writes
dplan_add_test(core_test SOURCES unit/core/core_test.cpp LIBS dplan_core)
# geometry
dplan_add_test(geometry_test SOURCES unit/geometry/polyline_test.cpp unit/geometry/polygon_test.cpp
               unit/geometry/box_test.cpp LIBS dplan_geometry)
# scenario model and store
dplan_add_test(scenario_test SOURCES unit/scenario/map_test.cpp unit/scenario/codec_test.cpp
               unit/scenario/route_inference_test.cpp unit/scenario/scenario_test.cpp
               LIBS dplan_scenario dplan_proto)
dplan_add_test(store_test SOURCES unit/scenario/store_test.cpp LIBS dplan_scenario)
# importers (one cmake fragment per importer)
include(unit/io/womd.cmake)
include(unit/io/scenarionet.cmake)
include(unit/io/nuplan.cmake)
include(unit/io/fuzz.cmake)
# modules developed alongside: one cmake fragment each
foreach(fragment unit/metrics/metrics.cmake unit/sim/sim.cmake unit/planners/planners.cmake
                 unit/planners/pdm.cmake unit/planners/diffusion.cmake unit/features/features.cmake unit/model/model.cmake
                 unit/diffusion/diffusion.cmake unit/world/world.cmake unit/train/train.cmake
                 unit/viz/viz.cmake unit/guidance/guidance.cmake golden/golden.cmake
                 unit/runner/runner.cmake unit/aggregate/aggregate.cmake unit/deploy/deploy.cmake)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${fragment})
    include(${fragment})
  endif()
endforeach()
# command line
include(integration/cli.cmake)
# the Python module
include(python/python.cmake)
# the source tree's structure: no function body longer than 150 lines (tools/function_lengths.py)
add_test(NAME function_length_test
         COMMAND /usr/bin/python3 -m unittest -v test_function_lengths
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/tools)
set_tests_properties(function_length_test PROPERTIES LABELS "unit" TIMEOUT 120
  ENVIRONMENT "DPLAN_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")
