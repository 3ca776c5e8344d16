# Terrain system: the seeded height field, its normals and mesh (paper §6) and the clear sky.
add_library(cu_terrain OBJECT
  systems/terrain/terrain.c
  systems/terrain/sky.c)
target_link_libraries(cu_terrain PUBLIC m)
cu_add_test(test_terrain SOURCES tests/unit/test_terrain.c LIBS cu_terrain)
cu_add_test(test_sky SOURCES tests/unit/test_sky.c LIBS cu_terrain)
