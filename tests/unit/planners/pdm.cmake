dplan_add_test(pdm_test SOURCES unit/planners/pdm_test.cpp LIBS dplan_planners dplan_sim)
