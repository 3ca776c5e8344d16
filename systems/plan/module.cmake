# plan — the bake plan (docs/plan.md): what a scene needs baked and scheduled, what is left out and
# why, estimates and the saving (docs/plan.md); the command `cumulus plan`. bake_plan.c is the
# bake following a plan (cu_bake_scene_planned): it builds on cloud_bake, which knows no plan.
add_library(cu_plan STATIC
  systems/plan/plan.c
  systems/plan/bake_plan.c)
cu_module_include(cu_plan systems/plan)
target_link_libraries(cu_plan PUBLIC cu_cloud_bake cu_scene cu_core m
                      PRIVATE cu_cloud_blend cu_cloud_model PkgConfig::CJSON)
cu_add_test(test_plan SOURCES tests/unit/test_plan.c LIBS cu_plan cu_cloud_blend PkgConfig::CJSON TIMEOUT 120)
cu_add_test(test_fields SOURCES tests/unit/test_fields.c LIBS cu_plan LABELS scene TIMEOUT 120)
cu_add_test(test_bake_plan SOURCES tests/unit/test_bake_plan.c LIBS cu_plan PkgConfig::CJSON TIMEOUT 120)
if(CUMULUS_TESTS)
  add_dependencies(test_plan cumulus)
  set_tests_properties(test_plan PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
endif()
if(CUMULUS_GL)
  # The commands follow the plan by default (render, bake; --no-plan bakes everything): through
  # the built executable, and the cloud source in-process (reloads re-plan), EGL headless.
  cu_add_test(test_plan_cli SOURCES tests/unit/test_plan_cli.c LIBS cu_billboard_gl PkgConfig::CJSON LABELS gfx TIMEOUT 300)
  if(CUMULUS_TESTS)
    add_dependencies(test_plan_cli cumulus)
    set_tests_properties(test_plan_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
    if(CUMULUS_SANITIZE)
      # as the other GL tests: Mesa's unattributable leaks (in-process and in the child processes)
      set_property(TEST test_plan_cli APPEND PROPERTY ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
    endif()
  endif()
endif()
if(CUMULUS_GL)
  # Pruned frames against unpruned ones on the GPU (EGL headless): the run time following a plan
  # draws what the run time baking everything draws, within 1/255 (docs/plan.md).
  cu_add_test(test_plan_gpu SOURCES tests/unit/test_plan_gpu.c LIBS cu_billboard_gl PkgConfig::EPOXY LABELS gfx TIMEOUT 300)
  if(CUMULUS_TESTS AND CUMULUS_SANITIZE)
    # as the other GL tests (top-level CMakeLists.txt): Mesa's unattributable leaks, ASan/UBSan stay on
    set_property(TEST test_plan_gpu APPEND PROPERTY ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
  endif()
endif()
