# The planner robustness suite: every registered planner on broken scenes.
dplan_add_test(robustness_test SOURCES unit/planners/robustness_test.cpp
               LIBS dplan_planners dplan_metrics dplan_sim)
if(TARGET dplan_diffusion_planner)
  target_link_libraries(robustness_test PRIVATE dplan_diffusion_planner dplan_model)
  target_compile_definitions(robustness_test PRIVATE DPLAN_HAVE_DIFFUSION=1)
endif()
