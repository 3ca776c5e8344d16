# cloud_bake — projection (ray casting), views, manifest and cache of paper §5.3/§6.1 (SPEC §3–4, §6),
# and the commands built on them: `cumulus bake`, `cumulus render --mode volume`, `cumulus bench bake`.
add_library(cu_cloud_bake OBJECT
  systems/cloud_bake/raycast.c
  systems/cloud_bake/bake.c
  systems/cloud_bake/manifest.c)
target_link_libraries(cu_cloud_bake PUBLIC PkgConfig::CJSON m)
cu_add_test(test_raycast SOURCES tests/unit/test_raycast.c
  LIBS cu_cloud_bake cu_cloud_model cu_cloud_light cu_scene cu_ecs PkgConfig::CJSON TIMEOUT 60)
cu_add_test(test_bake SOURCES tests/unit/test_bake.c
  LIBS cu_cloud_bake cu_cloud_model cu_cloud_light cu_scene cu_ecs PkgConfig::CJSON TIMEOUT 120)
list(APPEND CU_APP_SOURCES app/cmd_bake.c app/render_volume.c app/bench_bake.c)
# The CLI tests run the built binary (SPEC §6 exit codes, --json shape, cache, threads).
cu_add_test(test_bake_cli SOURCES tests/unit/test_bake_cli.c LIBS PkgConfig::CJSON TIMEOUT 120)
if(CUMULUS_TESTS)
  add_dependencies(test_bake_cli cumulus)
  set_tests_properties(test_bake_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
endif()
