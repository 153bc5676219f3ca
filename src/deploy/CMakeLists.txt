# dplan::deploy: the Diffusion Planner for a driving stack, in the stack's own terms (docs/api.md).
if(TARGET dplan_diffusion_planner)
  dplan_library(dplan_deploy
    SOURCES planner.cpp
    PUBLIC_DEPS dplan_core
    PRIVATE_DEPS dplan_diffusion_planner dplan_sim dplan_scenario fmt::fmt)
endif()
