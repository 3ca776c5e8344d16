# frame — one frame of a scene (only with CUMULUS_GL): the GL session (context + gfx + renderer),
# the terrain's GPU mesh and albedo, the sky parameters, and the clouds of the cloud source the
# caller passes (cu_gfx_scene_make). Used by the commands, the playthrough host and the API.
if(CUMULUS_GL)
  add_library(cu_frame STATIC systems/frame/gfx_scene.c)
  cu_module_include(cu_frame systems/frame)
  target_link_libraries(cu_frame PUBLIC cu_gfx cu_platform cu_terrain cu_scene cu_core m)
  # Headless tests (EGL surfaceless; no display needed).
  cu_add_test(test_gfx SOURCES tests/unit/test_gfx.c LIBS cu_frame PkgConfig::EPOXY LABELS gfx TIMEOUT 120)
  # The window needs a display: under ctest it runs inside xvfb-run (Debian package xvfb).
  cu_add_test(test_gfx_window SOURCES tests/unit/test_gfx_window.c LIBS cu_frame
              LABELS gfx TIMEOUT 120 ARGS no_display) # the plain run: only the no-display case
  if(CUMULUS_TESTS)
    find_program(CU_XVFB_RUN xvfb-run)
    if(CU_XVFB_RUN)
      add_test(NAME test_gfx_window_xvfb
               COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1024x768x24" $<TARGET_FILE:test_gfx_window>
               WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
      set_tests_properties(test_gfx_window_xvfb PROPERTIES LABELS gfx TIMEOUT 120 SKIP_RETURN_CODE ${CU_TEST_SKIP_STATUS})
    endif()
  endif()
endif()
