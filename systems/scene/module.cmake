# Scene files (docs/scene.md: format, limits, paths): reflection tables, JSON load and
# save with positions, the embedded default scene, path resolution, `cumulus scene`.
set(CU_SCENE_DEFAULT_JSON ${CMAKE_SOURCE_DIR}/assets/scenes/default.json)
set(CU_SCENE_DEFAULT_C ${CMAKE_BINARY_DIR}/generated/scene_default_json.c)
add_custom_command(
  OUTPUT ${CU_SCENE_DEFAULT_C}
  COMMAND ${CMAKE_COMMAND} -DIN=${CU_SCENE_DEFAULT_JSON} -DOUT=${CU_SCENE_DEFAULT_C}
          -DSYMBOL=cu_scene_default_json -P ${CMAKE_SOURCE_DIR}/systems/scene/embed_scene.cmake
  DEPENDS ${CU_SCENE_DEFAULT_JSON} ${CMAKE_SOURCE_DIR}/systems/scene/embed_scene.cmake
  COMMENT "Embedding assets/scenes/default.json"
  VERBATIM)

add_library(cu_scene STATIC
  systems/scene/scene_types.c
  systems/scene/scene_io.c
  systems/scene/scene_check.c
  systems/scene/scene_path.c
  systems/scene/scene_fields.c
  ${CU_SCENE_DEFAULT_C})
cu_module_include(cu_scene systems/scene)
target_link_libraries(cu_scene PUBLIC cu_solar cu_doc cu_ecs cu_core Threads::Threads m PRIVATE PkgConfig::CJSON)

cu_add_test(test_scene SOURCES tests/unit/test_scene.c LIBS cu_scene cu_terrain LABELS scene TIMEOUT 120)

# The command line as outside scripts see it (exit codes, file:line:col, canonical assets, docs).
if(CUMULUS_TESTS)
  add_test(NAME test_scene_cli
           COMMAND ${CMAKE_COMMAND} -DCUMULUS=$<TARGET_FILE:cumulus> -DSRC=${CMAKE_SOURCE_DIR}
                   -DTMP=${CMAKE_BINARY_DIR}/test-tmp/scene-cli -P ${CMAKE_SOURCE_DIR}/systems/scene/test_scene_cli.cmake)
  set_tests_properties(test_scene_cli PROPERTIES LABELS scene TIMEOUT 120)
endif()
