# The library runner (thread pool, run directory, shards and their merge) against the CLI, so
# only where the dplan executable is built (not in the sanitizer build, DPLAN_BUILD_APPS=OFF).
if(TARGET dplan_runner AND TARGET dplan)
  dplan_add_test(runner_test SOURCES unit/runner/runner_test.cpp LIBS dplan_runner dplan_planners TIMEOUT 300)
  add_dependencies(runner_test dplan)
endif()
