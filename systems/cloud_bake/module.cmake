# cloud_bake — projection (ray casting), views, manifest and cache of paper §5.3/§6.1 (docs/contract.md §3–4, §6),
# and the commands built on them: `cumulus bake`, `cumulus render --mode volume`, `cumulus bench bake`.
# The bake following a plan (bake_plan.c) is systems/plan's: this module knows no plan.
add_library(cu_cloud_bake STATIC
  systems/cloud_bake/raycast.c
  systems/cloud_bake/bake.c
  systems/cloud_bake/manifest.c)
cu_module_include(cu_cloud_bake systems/cloud_bake)
# manifest.c's --cache is the general disk cache (engine/assets).
target_link_libraries(cu_cloud_bake PUBLIC cu_cloud_light cu_cloud_model cu_scene cu_core m
                      PRIVATE cu_assets PkgConfig::CJSON)
cu_add_test(test_raycast SOURCES tests/unit/test_raycast.c LIBS cu_cloud_bake TIMEOUT 60)
cu_add_test(test_bake SOURCES tests/unit/test_bake.c LIBS cu_cloud_bake cu_assets TIMEOUT 120)
# The CLI tests run the built binary (docs/contract.md §6.3 exit codes, --json shape, cache, threads).
cu_add_test(test_bake_cli SOURCES tests/unit/test_bake_cli.c LIBS PkgConfig::CJSON TIMEOUT 120)
if(CUMULUS_TESTS)
  add_dependencies(test_bake_cli cumulus)
  set_tests_properties(test_bake_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
endif()
