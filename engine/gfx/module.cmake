# engine/gfx — the OpenGL 3.3 renderer (only with CUMULUS_GL): resources behind typed handles,
# the upload budget, shaders from assets/shaders, and the frame (sky, terrain, cloud billboards).
if(CUMULUS_GL)
  add_library(cu_gfx OBJECT
    engine/gfx/gl_gfx.c
    engine/gfx/gl_renderer.c)
  target_link_libraries(cu_gfx PUBLIC PkgConfig::EPOXY m)
endif()
if(CUMULUS_GL)
  list(APPEND CU_APP_SOURCES app/gfx_scene.c app/render_billboard.c app/cmd_view.c app/bench_frame.c)
endif()
if(CUMULUS_GL)
  # Headless tests (EGL surfaceless; no display needed). cu_terrain is declared later by
  # systems/terrain/module.cmake; CMake resolves the name when it generates.
  cu_add_test(test_gfx SOURCES tests/unit/test_gfx.c app/gfx_scene.c
              LIBS cu_gfx cu_platform cu_terrain cu_scene cu_ecs PkgConfig::EPOXY PkgConfig::EGL PkgConfig::GLFW
              LABELS gfx TIMEOUT 120)
endif()
if(CUMULUS_GL)
  # The window needs a display: under ctest it runs inside xvfb-run (Debian package xvfb).
  cu_add_test(test_gfx_window SOURCES tests/unit/test_gfx_window.c app/gfx_scene.c
              LIBS cu_gfx cu_platform cu_terrain cu_scene cu_ecs PkgConfig::EPOXY PkgConfig::EGL PkgConfig::GLFW
              LABELS gfx TIMEOUT 120 ARGS no_display) # the plain run: only the no-display case
  if(CUMULUS_TESTS)
    find_program(CU_XVFB_RUN xvfb-run)
    if(CU_XVFB_RUN)
      add_test(NAME test_gfx_window_xvfb
               COMMAND ${CU_XVFB_RUN} -a -s "-screen 0 1024x768x24" $<TARGET_FILE:test_gfx_window>
               WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
      set_tests_properties(test_gfx_window_xvfb PROPERTIES LABELS gfx TIMEOUT 120)
      set_tests_properties(test_gfx_window_xvfb PROPERTIES SKIP_RETURN_CODE ${CU_TEST_SKIP_STATUS})
    endif()
    # The commands as scripts call them: headless render with no display, the window under Xvfb,
    # bad flags → exit 2.
    add_test(NAME test_gfx_cli
             COMMAND ${CMAKE_COMMAND} -DCUMULUS=$<TARGET_FILE:cumulus> -DSRC=${CMAKE_SOURCE_DIR}
                     -DTMP=${CMAKE_BINARY_DIR}/test-tmp/gfx-cli -DXVFB_RUN=${CU_XVFB_RUN}
                     -P ${CMAKE_SOURCE_DIR}/engine/gfx/test_gfx_cli.cmake)
    set_tests_properties(test_gfx_cli PROPERTIES LABELS gfx TIMEOUT 180)
  endif()
endif()
