# The cumulus executable: main.c and the commands (each command file registers itself at
# start-up). The top layer: it links every module it drives and is the only code, besides the
# public API's CUMULUS_ASSETS fallback, that reads CUMULUS_* environment variables.
set(CU_APP_SOURCES
  app/main.c app/cmd_render.c app/cmd_bench.c app/cmd_scene.c app/cmd_bake.c app/cmd_plan.c
  app/cmd_inspect.c app/cmd_slab.c app/cmd_report.c app/cmd_play.c app/cmd_demo.c
  app/render_volume.c app/render_reference.c
  app/bench_ecs.c app/bench_bake.c app/bench_blend.c app/bench_clouds.c app/bench_reload.c app/bench_day.c)
set(CU_APP_LIBS cu_report cu_reference cu_playthrough cu_billboard cu_plan cu_cloud_bake cu_cloud_blend cu_cloud_light
    cu_cloud_model cu_terrain cu_scene cu_assets cu_jobs cu_ecs cu_core PkgConfig::CJSON)
if(CUMULUS_GL)
  list(APPEND CU_APP_SOURCES app/clouds.c app/cmd_view.c app/render_billboard.c)
  # `bench list` shows the benches in registration (= source) order: frame right after ecs.
  list(FIND CU_APP_SOURCES app/bench_ecs.c _cu_ecs_at)
  math(EXPR _cu_ecs_at "${_cu_ecs_at} + 1")
  list(INSERT CU_APP_SOURCES ${_cu_ecs_at} app/bench_frame.c)
  list(APPEND CU_APP_SOURCES app/bench_sky.c)
  list(APPEND CU_APP_LIBS cu_playthrough_gl cu_billboard_gl cu_frame cu_gfx cu_platform)
endif()
if(CUMULUS_EDITOR)
  list(APPEND CU_APP_SOURCES app/cmd_edit.c)
  list(APPEND CU_APP_LIBS cu_editor_gl cu_editor)
endif()
add_executable(cumulus ${CU_APP_SOURCES})
cu_module_include(cumulus app)
target_link_libraries(cumulus PRIVATE ${CU_APP_LIBS} m Threads::Threads)
if(CUMULUS_GL AND CUMULUS_TESTS)
  # `cumulus bench sky --json`: the object's keys and their agreement, small N (docs/sky_scale.md).
  add_test(NAME test_bench_sky
           COMMAND ${CMAKE_COMMAND} -DCUMULUS=$<TARGET_FILE:cumulus> -DTMP=${CMAKE_BINARY_DIR}/test-tmp/bench-sky
                   -P ${CMAKE_SOURCE_DIR}/app/test_bench_sky.cmake)
  set_tests_properties(test_bench_sky PROPERTIES LABELS gfx TIMEOUT 180)
  add_test(NAME test_report_sun_lag
           COMMAND ${CMAKE_COMMAND} -DCUMULUS=$<TARGET_FILE:cumulus> -DSCENE=${CMAKE_SOURCE_DIR}/assets/scenes/single_cloud.json
                   -DTMP=${CMAKE_BINARY_DIR}/report-sun-lag -P ${CMAKE_SOURCE_DIR}/app/test_report_sun_lag.cmake)
  set_tests_properties(test_report_sun_lag PROPERTIES TIMEOUT 300)
endif()
