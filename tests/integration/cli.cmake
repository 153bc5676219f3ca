if(TARGET dplan)
  dplan_add_test(cli_test SOURCES integration/cli_test.cpp LIBS dplan_scenario dplan_nuplan_fixture
                 LABELS integration)
  add_dependencies(cli_test dplan)
endif()
