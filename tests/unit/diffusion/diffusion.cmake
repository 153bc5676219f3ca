# VP-SDE, DPM-Solver++ and the training loss.
if(TARGET dplan_diffusion)
  dplan_add_test(diffusion_test
    SOURCES unit/diffusion/sampler_test.cpp unit/diffusion/loss_test.cpp
    LIBS dplan_diffusion LABELS unit)
  target_precompile_headers(diffusion_test PRIVATE <torch/torch.h> <gtest/gtest.h>)
endif()
