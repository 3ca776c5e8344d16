# The reference renderer (docs/reference.md): path tracer, slab validation, and their commands.
add_library(cu_reference OBJECT
  systems/reference/reference.c
  systems/reference/slab.c)
target_link_libraries(cu_reference PUBLIC m)
cu_add_test(test_reference SOURCES tests/unit/test_reference.c LIBS cu_reference cu_cloud_light cu_cloud_model TIMEOUT 120)
list(APPEND CU_APP_SOURCES app/render_reference.c app/cmd_slab.c)
