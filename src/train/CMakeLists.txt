# dplan::train: the official training recipe (augmentation, optimiser, schedule, EMA, loop,
# checkpoints, distributed data parallel).
dplan_library(dplan_train
  SOURCES augmentation.cpp schedule.cpp distributed.cpp data.cpp config.cpp trainer.cpp detail/step.cpp
          detail/caching_allocator.cpp bench.cpp launch.cpp
  PUBLIC_DEPS dplan_core dplan_features dplan_model dplan_diffusion torch
  PRIVATE_DEPS dplan_feature_tensors nlohmann_json::nlohmann_json fmt::fmt)
target_precompile_headers(dplan_train PRIVATE <torch/torch.h>)
