if(TARGET dplan_train)
  dplan_add_test(train_test SOURCES unit/train/augmentation_test.cpp unit/train/distributed_test.cpp
                 unit/train/schedule_test.cpp unit/train/trainer_test.cpp unit/train/launch_test.cpp LIBS dplan_train)
  if(TARGET dplan)
    add_dependencies(train_test dplan)
  endif()
  target_precompile_headers(train_test PRIVATE <torch/torch.h>)
endif()
