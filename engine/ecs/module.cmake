# ECS core and field reflection (docs/ecs.md).
add_library(cu_ecs OBJECT
  engine/ecs/ecs.c
  engine/ecs/reflect.c)
target_link_libraries(cu_ecs PUBLIC m)
cu_add_test(test_reflect SOURCES tests/unit/test_reflect.c LIBS cu_ecs)
cu_add_test(test_ecs SOURCES tests/unit/test_ecs.c LIBS cu_ecs)
list(APPEND CU_APP_SOURCES app/bench_ecs.c)
