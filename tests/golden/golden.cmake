# Golden test: the network and sampler against tests/golden/make_golden.py's reference.
if(TARGET dplan_model)
  dplan_add_test(golden_test SOURCES golden/golden_test.cpp LIBS dplan_model LABELS golden)
  target_precompile_headers(golden_test PRIVATE <torch/torch.h> <gtest/gtest.h>)
  target_compile_definitions(golden_test PRIVATE DPLAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
