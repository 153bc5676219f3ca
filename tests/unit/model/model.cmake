# Model tests (network, normalizers, checkpoints, one plan). One executable, one precompiled
# <torch/torch.h>: libtorch translation units are slow to compile.
if(TARGET dplan_model)
  dplan_add_test(model_test
    SOURCES unit/model/model_test.cpp unit/model/normalizer_test.cpp unit/model/checkpoint_test.cpp
            unit/model/inference_test.cpp unit/model/fused_test.cpp
    LIBS dplan_model LABELS unit)
  target_precompile_headers(model_test PRIVATE <torch/torch.h> <gtest/gtest.h>)
  target_compile_definitions(model_test PRIVATE DPLAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

  # tools/export_official_checkpoint.py on a synthetic state_dict (Debian's python3-torch); its
  # dplan import check needs the dplan target built and skips without it.
  add_test(NAME model_export_tool_test
           COMMAND /usr/bin/python3 -m unittest -v test_export_official_checkpoint
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/tools)
  set_tests_properties(model_export_tool_test PROPERTIES LABELS "unit" TIMEOUT 600
    ENVIRONMENT "DPLAN_BINARY_DIR=${PROJECT_BINARY_DIR};DPLAN_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")
endif()
