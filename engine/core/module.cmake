add_library(cu_core STATIC
  engine/core/log.c
  engine/core/util.c
  engine/core/image.c
  engine/core/texenc.c)
cu_module_include(cu_core engine/core)
target_link_libraries(cu_core PUBLIC PkgConfig::STB Threads::Threads m)
cu_add_test(test_texenc SOURCES tests/unit/test_texenc.c LIBS cu_core TIMEOUT 60)
