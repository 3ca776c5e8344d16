# billboard — cloud entities at run time (paper §6.2–6.4, docs/contract.md §5): the Cloud, Billboard,
# CloudViews, Blend and ShadowCaster components, the bake-dispatch / blend / shadow systems
# (cu_clouds_import) and, with GL, the renderer's cloud source (cloud_source.c).
add_library(cu_billboard OBJECT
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
target_link_libraries(cu_billboard PUBLIC PkgConfig::CJSON m)
set(CU_RUNTIME_LIBS cu_billboard cu_cloud_blend cu_cloud_bake cu_cloud_light cu_cloud_model cu_terrain
    cu_scene cu_ecs cu_jobs cu_assets PkgConfig::CJSON)
list(APPEND CU_APP_SOURCES app/bench_clouds.c app/bench_reload.c)
cu_add_test(test_runtime SOURCES tests/unit/test_runtime.c LIBS ${CU_RUNTIME_LIBS} TIMEOUT 120)
# The run-time's staleness, progressive bake, hot reload, JSON events (threaded: tsan)
cu_add_test(test_runtime_reload SOURCES tests/unit/test_runtime_reload.c LIBS ${CU_RUNTIME_LIBS} LABELS tsan TIMEOUT 120)
if(CUMULUS_GL)
  # The renderer's cloud source (engine/gfx textures, app/gfx_scene.h's hook) and its
  # registration: compiled into the executable (and the GPU tests), not into cu_billboard, so the
  # module's own tests need no GL.
  list(APPEND CU_APP_SOURCES systems/billboard/cloud_source.c systems/billboard/cloud_gpu_gl.c app/cmd_clouds.c)
  # (the source follows the bake plan: systems/plan and the bake's plan bridge)
  cu_add_test(test_runtime_gpu SOURCES tests/unit/test_runtime_gpu.c app/gfx_scene.c systems/billboard/cloud_source.c systems/billboard/cloud_gpu_gl.c
              systems/cloud_bake/bake_plan.c
              LIBS cu_plan ${CU_RUNTIME_LIBS} cu_gfx cu_platform PkgConfig::EPOXY PkgConfig::EGL PkgConfig::GLFW PkgConfig::STB
              LABELS gfx TIMEOUT 300)
  # --log-json of the run-time through `cumulus render` (EGL headless)
  cu_add_test(test_runtime_cli SOURCES tests/unit/test_runtime_cli.c LIBS PkgConfig::CJSON LABELS gfx TIMEOUT 120)
  if(CUMULUS_TESTS)
    add_dependencies(test_runtime_cli cumulus)
    set_tests_properties(test_runtime_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
  endif()
endif()
