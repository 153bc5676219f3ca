# PDM-Closed as a teacher and the aggregation rounds, on the tiny SUMO world.
if(TARGET dplan_aggregate AND TARGET dplan_world)
  dplan_add_test(aggregate_test SOURCES unit/aggregate/aggregate_test.cpp
                 LIBS dplan_aggregate dplan_world dplan_planners dplan_model dplan_train TIMEOUT 600
                 LABELS slow)
  target_precompile_headers(aggregate_test PRIVATE <torch/torch.h> <gtest/gtest.h>)
endif()
