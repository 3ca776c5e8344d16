# engine/platform — GL contexts: the GLFW window and the EGL headless context (only with CUMULUS_GL).
if(CUMULUS_GL)
  add_library(cu_platform OBJECT
    engine/platform/platform_egl.c
    engine/platform/platform_glfw.c)
  target_link_libraries(cu_platform PUBLIC PkgConfig::GLFW PkgConfig::EGL)
endif()
