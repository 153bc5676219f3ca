# dplan::aggregate: PDM-Closed as a teacher and data-aggregation rounds (DAgger) for the
# Diffusion Planner (needs the learned planner, PDM-Closed and the trainer).
if(TARGET dplan_train AND TARGET dplan_diffusion_planner AND DPLAN_HAVE_PDM)
  dplan_library(dplan_aggregate
    SOURCES teacher.cpp rounds.cpp diagnostics.cpp
    PUBLIC_DEPS dplan_runner dplan_features dplan_metrics dplan_sim
    PRIVATE_DEPS dplan_train dplan_planners dplan_diffusion_planner dplan_model nlohmann_json::nlohmann_json fmt::fmt torch)
endif()
