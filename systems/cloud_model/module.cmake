add_library(cu_cloud_model OBJECT
  systems/cloud_model/cloud_model.c)
target_link_libraries(cu_cloud_model PUBLIC m)
cu_add_test(test_cloud_model SOURCES tests/unit/test_cloud_model.c LIBS cu_cloud_model)
