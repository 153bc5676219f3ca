dplan_add_test(womd_importer_test SOURCES unit/io/womd_importer_test.cpp unit/io/lane_inference_test.cpp
               LIBS dplan_io)
