# The Diffusion Planner as a closed-loop planner (needs the model and feature modules).
if(TARGET dplan_model AND TARGET dplan_features)
  dplan_library(dplan_diffusion_planner
    SOURCES diffusion_planner.cpp plan_json.cpp factories.cpp
    PUBLIC_DEPS dplan_sim dplan_features nlohmann_json::nlohmann_json
    PRIVATE_DEPS dplan_model dplan_metrics dplan_feature_tensors torch)
  target_precompile_headers(dplan_diffusion_planner PRIVATE <torch/torch.h>)
  target_compile_definitions(dplan_diffusion_planner PRIVATE
    DPLAN_DEFAULT_MODEL="${PROJECT_SOURCE_DIR}/models/dplan-world.dpt")
  target_link_libraries(dplan_planners PRIVATE dplan_diffusion_planner)
  dplan_planner_module(diffusion_planner_factories)
  # diffusion-refine: diffusion samples judged by PDM-Closed's scorer (lives with PDM).
  if(DPLAN_HAVE_PDM)
    target_sources(dplan_planners PRIVATE ${PROJECT_SOURCE_DIR}/src/planners/diffusion_refine_planner.cpp)
    dplan_planner_module(diffusion_refine_planner_factories)
  endif()
endif()
