add_library(cu_cloud_model STATIC
  systems/cloud_model/cloud_model.c)
cu_module_include(cu_cloud_model systems/cloud_model)
target_link_libraries(cu_cloud_model PUBLIC cu_scene cu_core m)
cu_add_test(test_cloud_model SOURCES tests/unit/test_cloud_model.c LIBS cu_cloud_model)
