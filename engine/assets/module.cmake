# assets — the disk cache, the CPU/GPU texture caches, the hot-reload watcher and the --log-json
# events, with their fault and crash safety (docs/caches.md, docs/reliability.md).
add_library(cu_assets STATIC
  engine/assets/events.c
  engine/assets/disk_cache.c
  engine/assets/texcache.c
  engine/assets/watch.c)
cu_module_include(cu_assets engine/assets)
target_link_libraries(cu_assets PUBLIC cu_core Threads::Threads PRIVATE PkgConfig::CJSON)
cu_add_test(test_cache SOURCES tests/unit/test_cache.c LIBS cu_assets PkgConfig::CJSON TIMEOUT 60)
# kill -9 test: a victim process that writes entries until it is killed (tests/crash/).
if(CUMULUS_TESTS)
  add_executable(cu_cache_writer tests/crash/cache_writer.c)
  target_link_libraries(cu_cache_writer PRIVATE cu_assets cu_test_support PkgConfig::CJSON Threads::Threads m)
endif()
cu_add_test(test_cache_crash SOURCES tests/unit/test_cache_crash.c LIBS cu_assets PkgConfig::CJSON TIMEOUT 120)
if(CUMULUS_TESTS)
  add_dependencies(test_cache_crash cu_cache_writer)
  set_tests_properties(test_cache_crash PROPERTIES ENVIRONMENT "CU_CACHE_WRITER=$<TARGET_FILE:cu_cache_writer>")
endif()
cu_add_test(test_cache_tex SOURCES tests/unit/test_cache_tex.c LIBS cu_assets PkgConfig::CJSON LABELS tsan TIMEOUT 60)
cu_add_test(test_watch SOURCES tests/unit/test_watch.c LIBS cu_assets TIMEOUT 60)
cu_add_test(test_cache_threads SOURCES tests/unit/test_cache_threads.c LIBS cu_assets PkgConfig::CJSON LABELS tsan TIMEOUT 60)
# kill -9 in the middle of `cumulus bake --cache`, through the CLI (the binary from CUMULUS_BIN).
cu_add_test(test_cache_bake_crash SOURCES tests/unit/test_cache_bake_crash.c LIBS PkgConfig::CJSON TIMEOUT 300)
if(CUMULUS_TESTS)
  add_dependencies(test_cache_bake_crash cumulus)
  set_tests_properties(test_cache_bake_crash PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
endif()
