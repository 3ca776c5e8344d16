add_library(cu_core OBJECT
  engine/core/log.c
  engine/core/util.c
  engine/core/image.c)
target_link_libraries(cu_core PUBLIC PkgConfig::STB Threads::Threads m)
