# cloud_bake — projection (ray casting), views, manifest and cache of paper §5.3/§6.1 (docs/contract.md §3–4, §6),
# and the commands built on them: `cumulus bake`, `cumulus render --mode volume`, `cumulus bench bake`.
add_library(cu_cloud_bake OBJECT
  systems/cloud_bake/raycast.c
  systems/cloud_bake/bake.c
  systems/cloud_bake/manifest.c)
target_link_libraries(cu_cloud_bake PUBLIC PkgConfig::CJSON m)
# manifest.c's --cache is the general disk cache (engine/assets). Object files do not follow an
# OBJECT library's links to its consumers, so the assets objects are also offered as a static
# archive: a test that links cu_cloud_bake gets them on demand, and one that links cu_assets
# itself resolves every symbol from those objects first, so nothing is linked twice.
if(TARGET cu_assets)
  add_library(cu_bake_assets STATIC $<TARGET_OBJECTS:cu_assets>)
  target_link_libraries(cu_bake_assets PUBLIC PkgConfig::CJSON Threads::Threads)
  target_link_libraries(cu_cloud_bake PUBLIC cu_bake_assets)
endif()
cu_add_test(test_raycast SOURCES tests/unit/test_raycast.c
  LIBS cu_cloud_bake cu_cloud_model cu_cloud_light cu_scene cu_ecs PkgConfig::CJSON TIMEOUT 60)
cu_add_test(test_bake SOURCES tests/unit/test_bake.c
  LIBS cu_cloud_bake cu_cloud_model cu_cloud_light cu_scene cu_ecs PkgConfig::CJSON TIMEOUT 120)
list(APPEND CU_APP_SOURCES app/cmd_bake.c app/render_volume.c app/bench_bake.c systems/cloud_bake/bake_plan.c)
# The bake following a plan (systems/plan): bake_plan.c is compiled here, not into cu_cloud_bake.
cu_add_test(test_bake_plan SOURCES tests/unit/test_bake_plan.c systems/cloud_bake/bake_plan.c
  LIBS cu_cloud_bake cu_plan cu_cloud_blend cu_cloud_model cu_cloud_light cu_scene cu_ecs PkgConfig::CJSON TIMEOUT 120)
# The CLI tests run the built binary (docs/contract.md §6 exit codes, --json shape, cache, threads).
cu_add_test(test_bake_cli SOURCES tests/unit/test_bake_cli.c LIBS PkgConfig::CJSON TIMEOUT 120)
if(CUMULUS_TESTS)
  add_dependencies(test_bake_cli cumulus)
  set_tests_properties(test_bake_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
endif()
# The run time following a plan (cu_clouds_desc.plan): entities, products, shadow system
# and the texture counters of systems/billboard.
cu_add_test(test_bake_plan_runtime SOURCES tests/unit/test_bake_plan_runtime.c systems/cloud_bake/bake_plan.c
  LIBS cu_billboard cu_plan cu_cloud_blend cu_cloud_bake cu_cloud_light cu_cloud_model cu_terrain cu_scene cu_ecs
       cu_jobs cu_assets PkgConfig::CJSON TIMEOUT 120)
