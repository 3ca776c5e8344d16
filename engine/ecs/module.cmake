# ECS core and field reflection (docs/ecs.md).
add_library(cu_ecs STATIC
  engine/ecs/ecs.c
  engine/ecs/reflect.c)
cu_module_include(cu_ecs engine/ecs)
target_link_libraries(cu_ecs PUBLIC m PRIVATE cu_core)
cu_add_test(test_reflect SOURCES tests/unit/test_reflect.c LIBS cu_ecs)
cu_add_test(test_ecs SOURCES tests/unit/test_ecs.c LIBS cu_ecs)
