# billboard — cloud entities at run time (docs/runtime_systems.md; paper §6.2–6.4, docs/contract.md §5): the Cloud, Billboard,
# CloudViews, Blend and ShadowCaster components and the bake-dispatch / blend / shadow systems
# (cu_clouds_import). GL-free: the GL half (the renderer's cloud source) is systems/billboard_gl.
add_library(cu_billboard STATIC
  systems/billboard/cloud_module.c
  systems/billboard/cloud_components.c
  systems/billboard/cloud_plan.c
  systems/billboard/cloud_gpu_cache.c
  systems/billboard/cloud_bake_jobs.c
  systems/billboard/cloud_blend_weights.c
  systems/billboard/cloud_quads.c
  systems/billboard/cloud_reload.c
  systems/billboard/cloud_manifest.c
  systems/billboard/shadow.c)
cu_module_include(cu_billboard systems/billboard)
target_link_libraries(cu_billboard PUBLIC cu_cloud_bake cu_cloud_blend cu_terrain cu_assets cu_jobs cu_gfx cu_ecs cu_scene
                      cu_core m PRIVATE cu_plan cu_cloud_model cu_doc)
# The libraries of a test of the run time (also read by tests/fuzz/fuzz.cmake).
set(CU_RUNTIME_LIBS cu_billboard PkgConfig::CJSON)
cu_add_test(test_runtime SOURCES tests/unit/test_runtime.c LIBS ${CU_RUNTIME_LIBS} TIMEOUT 120)
# The run time's staleness, progressive bake, hot reload, JSON events (threaded: tsan)
cu_add_test(test_runtime_reload SOURCES tests/unit/test_runtime_reload.c LIBS ${CU_RUNTIME_LIBS} cu_plan LABELS tsan TIMEOUT 120)
# Time of day (docs/time_of_day.md): relight from the kept grid, never undrawn, cross-fade, superseded work
cu_add_test(test_time_of_day SOURCES tests/unit/test_time_of_day.c LIBS ${CU_RUNTIME_LIBS} LABELS tsan TIMEOUT 180)
# Compact layers encoded on the job workers, uploaded on the main thread (docs/sky_scale.md §1; tsan)
cu_add_test(test_layer_encode SOURCES tests/unit/test_layer_encode.c LIBS ${CU_RUNTIME_LIBS} LABELS tsan TIMEOUT 120)
# The run time following a plan (cu_clouds_desc.plan, docs/plan.md): entities, products, shadow system
# and the texture counters.
cu_add_test(test_bake_plan_runtime SOURCES tests/unit/test_bake_plan_runtime.c LIBS ${CU_RUNTIME_LIBS} cu_plan TIMEOUT 120)
if(CUMULUS_GL)
  # --log-json of the run-time through `cumulus render` (EGL headless)
  cu_add_test(test_runtime_cli SOURCES tests/unit/test_runtime_cli.c LIBS PkgConfig::CJSON LABELS gfx TIMEOUT 120)
  if(CUMULUS_TESTS)
    add_dependencies(test_runtime_cli cumulus)
    set_tests_properties(test_runtime_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
  endif()
endif()
