# The library runner (thread pool, run directory, shards and their merge) against the CLI.
if(TARGET dplan_runner)
  dplan_add_test(runner_test SOURCES unit/runner/runner_test.cpp LIBS dplan_runner dplan_planners TIMEOUT 300)
  if(TARGET dplan)
    add_dependencies(runner_test dplan)
  endif()
endif()
