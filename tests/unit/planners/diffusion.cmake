# The Diffusion Planner in the closed loop (a random-weight tiny model).
if(TARGET dplan_diffusion_planner)
  dplan_add_test(diffusion_planner_test SOURCES unit/planners/diffusion_planner_test.cpp
                 LIBS dplan_planners dplan_diffusion_planner dplan_model dplan_sim)
  target_precompile_headers(diffusion_planner_test PRIVATE <torch/torch.h> <gtest/gtest.h>)
  if(TARGET dplan_guidance)
    target_compile_definitions(diffusion_planner_test PRIVATE DPLAN_HAVE_GUIDANCE=1)
  endif()
endif()
