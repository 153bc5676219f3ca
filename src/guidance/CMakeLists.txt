# dplan_guidance: classifier guidance at inference (energies, the drivable-area field, the
# --guide specs and the hook that steers DPM-Solver++). Knows tensors and the model's plan().
dplan_library(dplan_guidance
  SOURCES energy.cpp collision_energy.cpp speed_energy.cpp comfort_energy.cpp drivable_energy.cpp
          official_collision_energy.cpp drivable_sdf.cpp guide_spec.cpp guidance.cpp
          detail/boxes.cpp detail/gauss_newton.cpp
  PUBLIC_DEPS dplan_model dplan_scenario dplan_core torch
  PRIVATE_DEPS dplan_metrics fmt::fmt)
target_precompile_headers(dplan_guidance PRIVATE <torch/torch.h>)
# The closed-loop Diffusion Planner takes guidance when this module is built.
if(TARGET dplan_diffusion_planner)
  target_link_libraries(dplan_diffusion_planner PRIVATE dplan_guidance)
  target_compile_definitions(dplan_diffusion_planner PRIVATE DPLAN_HAVE_GUIDANCE=1)
endif()
