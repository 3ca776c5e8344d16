# billboard — cloud entities at run time (issue 6; paper §6.2–6.4, SPEC §5): the Cloud, Billboard,
# CloudViews, Blend and ShadowCaster components, the bake-dispatch / blend / shadow systems
# (cu_clouds_import) and, with GL, the renderer's cloud source (cloud_source.c).
add_library(cu_billboard OBJECT
  systems/billboard/cloud_runtime.c
  systems/billboard/cloud_manifest.c
  systems/billboard/shadow.c)
target_link_libraries(cu_billboard PUBLIC PkgConfig::CJSON m)
set(CU_RUNTIME_LIBS cu_billboard cu_cloud_blend cu_cloud_bake cu_cloud_light cu_cloud_model cu_terrain
    cu_scene cu_ecs cu_jobs PkgConfig::CJSON)
cu_add_test(test_runtime SOURCES tests/unit/test_runtime.c LIBS ${CU_RUNTIME_LIBS} TIMEOUT 120)
