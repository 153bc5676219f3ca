# dplan::features: the official Diffusion Planner feature extraction (no libtorch).
dplan_library(dplan_features
  SOURCES feature_config.cpp feature_input.cpp feature_builder.cpp feature_sample.cpp
          route_correction.cpp dataset.cpp
  PUBLIC_DEPS dplan_scenario dplan_npz dplan_sim  # dplan_sim: sim_adapter.hpp (closed-loop input)
  PRIVATE_DEPS Boost::headers nlohmann_json::nlohmann_json)

# dplan::feature_tensors: samples as libtorch tensors, shared by the planner and training.
if(TARGET torch)
  dplan_library(dplan_feature_tensors
    SOURCES tensors.cpp
    PUBLIC_DEPS dplan_features torch)
endif()
