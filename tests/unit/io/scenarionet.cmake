# ScenarioNet importer tests (owned by the ScenarioNet importer work).
dplan_add_test(scenarionet_importer_test SOURCES unit/io/scenarionet_importer_test.cpp LIBS dplan_io)

# The .pkl -> JSON converter (tools/scenarionet_pkl_to_json.py). Debian's python3 has numpy;
# a pyenv python3 that comes first on PATH may not. Its dplan import check needs the dplan
# target built and skips without it.
add_test(NAME scenarionet_pkl_tool_test
         COMMAND /usr/bin/python3 -m unittest -v test_scenarionet_pkl_to_json
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/tools)
set_tests_properties(scenarionet_pkl_tool_test PROPERTIES LABELS "unit" TIMEOUT 300
  ENVIRONMENT "DPLAN_SHARED_DATA=${DPLAN_SHARED_DATA};DPLAN_BINARY_DIR=${PROJECT_BINARY_DIR};DPLAN_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")
