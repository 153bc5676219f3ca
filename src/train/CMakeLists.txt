# dplan::train: the official training recipe (augmentation, optimiser, schedule, EMA, loop,
# checkpoints, distributed data parallel).
dplan_library(dplan_train
  SOURCES augmentation.cpp schedule.cpp distributed.cpp
  PUBLIC_DEPS dplan_core torch)
target_precompile_headers(dplan_train PRIVATE <torch/torch.h>)
