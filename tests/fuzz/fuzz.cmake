# tests/fuzz/fuzz.cmake — fuzz targets (docs/reliability.md), their regression replay, limits and path tests.
#
# Included from the top-level CMakeLists.txt (after the modules and the app, so every cu_* target
# and `cumulus` exist). Two parts:
#  * always (when CUMULUS_TESTS): test_fuzz_regressions replays tests/fuzz/regressions/<target>/*
#    and tests/fuzz/corpus/<target>/* through the same entry points as the fuzzers
#    (tests/fuzz/fuzz_entry.c), so under the ASan build every crash once found stays fixed;
#    test_limits checks the limits and output paths through the library and the CLI; test_paths
#    the names written inside scripts and manifests (--allow-any-path); test_save_crash a scene
#    save under injected I/O faults (EIO, ENOSPC) and under kill -9 (docs/reliability.md).
#  * CUMULUS_FUZZ=ON (configure with CC=clang -DCUMULUS_SANITIZE=ON -DCUMULUS_GL=OFF): the
#    libFuzzer executables fuzz_<target>, all built by the `fuzz_targets` target. The engine's
#    object libraries get coverage instrumentation (-fsanitize=fuzzer-no-link) on top of ASan+UBSan.
#    tests/fuzz/smoke.sh runs them.
option(CUMULUS_FUZZ "Build the libFuzzer targets (clang, with CUMULUS_SANITIZE=ON)" OFF)

# Libraries the parsers need (the scene loader, the disk cache, the playthrough script reader).
# (the editor's GL-free core for its input scripts)
set(CU_FUZZ_LIBS cu_editor cu_scene cu_ecs cu_assets PkgConfig::CJSON PkgConfig::STB)
set(CU_FUZZ_DEFS)
if(TARGET cu_playthrough AND EXISTS ${CMAKE_SOURCE_DIR}/systems/playthrough/script.h)
  list(APPEND CU_FUZZ_LIBS cu_playthrough)
  list(APPEND CU_FUZZ_DEFS CU_FUZZ_HAVE_SCRIPT=1)
endif()
foreach(dep cu_cloud_model cu_terrain)
  if(TARGET ${dep})
    list(APPEND CU_FUZZ_LIBS ${dep})
  endif()
endforeach()

if(CUMULUS_TESTS OR CUMULUS_FUZZ)
  # The entry points (compiled once: the regression replay and, in the fuzz build, every fuzzer).
  add_library(cu_fuzz_entry STATIC tests/fuzz/fuzz_entry.c)
  target_link_libraries(cu_fuzz_entry PUBLIC ${CU_FUZZ_LIBS} cu_core cu_test_support m Threads::Threads)
  target_compile_definitions(cu_fuzz_entry PUBLIC ${CU_FUZZ_DEFS})
endif()

if(CUMULUS_TESTS)
  cu_add_test(test_fuzz_regressions SOURCES tests/unit/test_fuzz_regressions.c
              LIBS cu_fuzz_entry LABELS fuzz TIMEOUT 120)

  cu_add_test(test_limits SOURCES tests/unit/test_limits.c LIBS ${CU_FUZZ_LIBS} LABELS limits TIMEOUT 300)
  add_dependencies(test_limits cumulus)
  set_tests_properties(test_limits PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")

  # Paths named inside input files (scripts, manifests): library and CLI (--allow-any-path).
  set(CU_PATHS_SOURCES tests/unit/test_paths.c)
  set(CU_PATHS_DEFS)
  if(CUMULUS_EDITOR)
    list(APPEND CU_PATHS_DEFS CU_TEST_EDITOR=1) # (its cases run `cumulus edit`)
  endif()
  if(CU_RUNTIME_LIBS)
    list(APPEND CU_PATHS_DEFS CU_TEST_RUNTIME=1)
  endif()
  cu_add_test(test_paths SOURCES ${CU_PATHS_SOURCES} LIBS ${CU_FUZZ_LIBS} ${CU_RUNTIME_LIBS} LABELS limits TIMEOUT 300)
  target_compile_definitions(test_paths PRIVATE ${CU_PATHS_DEFS})
  add_dependencies(test_paths cumulus)
  set_tests_properties(test_paths PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")

  # A scene save under injected I/O faults and under kill -9 (tests/crash/scene_writer.c saves
  # through the editor's Ctrl+S when the editor core is built).
  add_executable(cu_scene_writer tests/crash/scene_writer.c)
  target_link_libraries(cu_scene_writer PRIVATE ${CU_FUZZ_LIBS} cu_core cu_test_support m Threads::Threads)
  if(CUMULUS_EDITOR)
    target_compile_definitions(cu_scene_writer PRIVATE CU_SW_EDITOR=1)
  endif()
  cu_add_test(test_save_crash SOURCES tests/unit/test_save_crash.c LIBS ${CU_FUZZ_LIBS} LABELS limits TIMEOUT 300)
  add_dependencies(test_save_crash cu_scene_writer)
  set_tests_properties(test_save_crash PROPERTIES ENVIRONMENT "CU_SCENE_WRITER=$<TARGET_FILE:cu_scene_writer>")
endif()

if(CUMULUS_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "CUMULUS_FUZZ needs clang (configure with CC=clang)")
  endif()
  if(NOT CUMULUS_SANITIZE)
    message(FATAL_ERROR "CUMULUS_FUZZ needs CUMULUS_SANITIZE=ON (libFuzzer runs under ASan+UBSan)")
  endif()
  # Coverage feedback inside the parsers, not only in the harness.
  foreach(lib cu_core cu_doc cu_scene cu_ecs cu_assets cu_playthrough cu_cloud_model cu_terrain cu_editor)
    if(TARGET ${lib})
      target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link)
    endif()
  endforeach()
  set(CU_FUZZ_TARGETS scene pfm png cache_record edit_script texenc)
  if(CU_FUZZ_DEFS)
    list(APPEND CU_FUZZ_TARGETS script)
  endif()
  # stb 2.27 computes NULL + 0 and memcpy(NULL, src, 0) for an empty first IDAT: undefined but
  # harmless, and not our code (docs/reliability.md). -w: stb is not held to our warning flags.
  set_source_files_properties(tests/fuzz/fuzz_stb.c PROPERTIES COMPILE_OPTIONS "-fno-sanitize=pointer-overflow,nonnull-attribute;-w")
  # The PNG decoder is compiled into the harness (fuzz_stb.c) so it is instrumented too.
  target_sources(cu_fuzz_entry PRIVATE tests/fuzz/fuzz_stb.c)
  target_compile_definitions(cu_fuzz_entry PUBLIC CU_FUZZ_STB_STATIC=1)
  target_compile_options(cu_fuzz_entry PRIVATE -fsanitize=fuzzer-no-link)
  # The libFuzzer wrapper (fuzz_target.c), compiled once; each target adds the one line that
  # names its entry point.
  add_library(cu_fuzz_target STATIC tests/fuzz/fuzz_target.c)
  target_compile_options(cu_fuzz_target PRIVATE -fsanitize=fuzzer)
  target_link_libraries(cu_fuzz_target PUBLIC cu_fuzz_entry)
  add_custom_target(fuzz_targets)
  foreach(t ${CU_FUZZ_TARGETS})
    set(main ${CMAKE_BINARY_DIR}/fuzz/fuzz_${t}.c)
    file(CONFIGURE OUTPUT ${main} CONTENT "/* generated by tests/fuzz/fuzz.cmake: the entry point of fuzz_${t} */
#include \"tests/fuzz/fuzz_entry.h\"
int (*const cu_fuzz_target_entry)(const uint8_t *data, size_t size) = cu_fuzz_${t};
")
    add_executable(fuzz_${t} ${main})
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(fuzz_${t} PRIVATE cu_fuzz_target)
    add_dependencies(fuzz_targets fuzz_${t})
  endforeach()
endif()
