# The stack-facing planner (dplan::deploy) against the planner it wraps, with the shipped model.
if(TARGET dplan_deploy)
  dplan_add_test(deploy_test SOURCES unit/deploy/deploy_test.cpp
                 LIBS dplan_deploy dplan_diffusion_planner dplan_sim dplan_scenario)
  target_compile_definitions(deploy_test PRIVATE
    DPLAN_TEST_MODEL="${PROJECT_SOURCE_DIR}/models/dplan-world.dpt")
endif()
