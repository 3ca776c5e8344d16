add_library(cu_cloud_light OBJECT
  systems/cloud_light/phase.c)
target_link_libraries(cu_cloud_light PUBLIC m)
cu_add_test(test_phase SOURCES tests/unit/test_phase.c LIBS cu_cloud_light)
