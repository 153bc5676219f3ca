# dplan::features: the official feature extraction, the .npy/.npz layer it writes with, and
# `dplan features build` end to end.
if(TARGET dplan_features)
  dplan_add_test(features_test
    SOURCES unit/features/features_test.cpp unit/features/npz_test.cpp
            unit/features/features_cli_test.cpp
    LIBS dplan_features dplan_io dplan_nuplan_fixture)
  if(TARGET dplan)
    add_dependencies(features_test dplan)
  endif()
endif()
