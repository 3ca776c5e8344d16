# engine/platform — GL contexts: the GLFW window and the EGL headless context (only with CUMULUS_GL).
if(CUMULUS_GL)
  add_library(cu_platform STATIC
    engine/platform/platform_egl.c
    engine/platform/platform_glfw.c)
  cu_module_include(cu_platform engine/platform)
  target_link_libraries(cu_platform PUBLIC cu_core PkgConfig::GLFW PkgConfig::EGL)
endif()
