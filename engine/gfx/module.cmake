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
              LIBS cu_gfx cu_platform cu_terrain PkgConfig::EPOXY PkgConfig::EGL PkgConfig::GLFW
              LABELS gfx TIMEOUT 120)
endif()
