# The Python module's tests (pytest from Debian's python3-pytest, on /usr/bin/python3): against
# the CLI on a tiny world, so only where both the module and the dplan executable are built.
if(TARGET dplan_python AND TARGET dplan)
  add_test(NAME python_module_test
           COMMAND /usr/bin/python3 -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python_module_test PROPERTIES LABELS "integration" TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;DPLAN_BINARY_DIR=${PROJECT_BINARY_DIR};SUMO_HOME=/usr/share/sumo;PYTHONDONTWRITEBYTECODE=1")
endif()
