# dplan_model: the Diffusion Planner network (official architecture and state_dict names),
# normalizers, weights and checkpoints, and one plan (encoder once + DPM-Solver++).
dplan_library(dplan_model
  SOURCES config.cpp inputs.cpp layers.cpp encoder.cpp decoder.cpp diffusion_planner.cpp
          normalizer.cpp checkpoint.cpp inference.cpp flops.cpp detail/linear_kernel.cpp
          detail/fused_ops.cpp
  PUBLIC_DEPS dplan_diffusion dplan_npz dplan_core torch
  PRIVATE_DEPS nlohmann_json::nlohmann_json)
# libtorch headers are heavy: one precompiled header for every translation unit.
target_precompile_headers(dplan_model PRIVATE <torch/torch.h>)
