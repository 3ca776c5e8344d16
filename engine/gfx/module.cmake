# engine/gfx — the OpenGL 3.3 renderer: resources behind typed handles, the upload budget, shaders
# from assets/shaders, and the frame (sky, terrain, cloud billboards). Built only with CUMULUS_GL;
# without GL the target holds only the headers (the cloud runtime names its types).
if(CUMULUS_GL)
  add_library(cu_gfx STATIC
    engine/gfx/gl_gfx.c
    engine/gfx/gl_renderer.c)
  cu_module_include(cu_gfx engine/gfx)
  target_link_libraries(cu_gfx PUBLIC cu_core PkgConfig::EPOXY m)
else()
  add_library(cu_gfx INTERFACE)
  cu_module_include(cu_gfx engine/gfx)
  target_link_libraries(cu_gfx INTERFACE cu_core)
endif()
if(CUMULUS_GL AND CUMULUS_TESTS)
  # The commands as scripts call them: headless render with no display, the window under Xvfb,
  # bad flags → exit 2.
  find_program(CU_XVFB_RUN xvfb-run)
  add_test(NAME test_gfx_cli
           COMMAND ${CMAKE_COMMAND} -DCUMULUS=$<TARGET_FILE:cumulus> -DSRC=${CMAKE_SOURCE_DIR}
                   -DTMP=${CMAKE_BINARY_DIR}/test-tmp/gfx-cli -DXVFB_RUN=${CU_XVFB_RUN}
                   -P ${CMAKE_SOURCE_DIR}/engine/gfx/test_gfx_cli.cmake)
  set_tests_properties(test_gfx_cli PROPERTIES LABELS gfx TIMEOUT 180)
endif()
