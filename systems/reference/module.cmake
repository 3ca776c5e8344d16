# The reference renderer (docs/reference.md): path tracer, slab validation, and their commands.
add_library(cu_reference STATIC
  systems/reference/reference.c
  systems/reference/slab.c)
cu_module_include(cu_reference systems/reference)
target_link_libraries(cu_reference PUBLIC cu_cloud_model cu_scene cu_core m PRIVATE cu_cloud_light)
cu_add_test(test_reference SOURCES tests/unit/test_reference.c LIBS cu_reference cu_cloud_light cu_cloud_model TIMEOUT 120)
