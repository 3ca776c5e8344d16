# Terrain system: the seeded height field, its normals and mesh (paper §6) and the clear sky.
add_library(cu_terrain STATIC
  systems/terrain/terrain.c
  systems/terrain/sky.c)
cu_module_include(cu_terrain systems/terrain)
target_link_libraries(cu_terrain PUBLIC cu_scene cu_core m)
cu_add_test(test_terrain SOURCES tests/unit/test_terrain.c LIBS cu_terrain)
cu_add_test(test_sky SOURCES tests/unit/test_sky.c LIBS cu_terrain)
