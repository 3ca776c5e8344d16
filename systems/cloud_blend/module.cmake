# Run-time view selection, triple-layer blend, under layer, billboard adjustment (docs/contract.md §5,
# paper §6.2–6.3), `cumulus inspect` and `cumulus bench blend`.
add_library(cu_cloud_blend OBJECT
  systems/cloud_blend/blend.c
  systems/cloud_blend/blend_scene.c
  systems/cloud_blend/blend_system.c)
target_link_libraries(cu_cloud_blend PUBLIC m)
cu_add_test(test_blend SOURCES tests/unit/test_blend.c
  LIBS cu_cloud_blend cu_cloud_model cu_scene cu_ecs PkgConfig::CJSON)
# The same file built with the check against cloud_bake's ring/under view placement; runs only
# the "baked" cases, so a module mid-edit elsewhere cannot stop test_blend from building.
cu_add_test(test_blend_bake SOURCES tests/unit/test_blend.c ARGS baked
  LIBS cu_cloud_blend cu_cloud_bake cu_cloud_light cu_cloud_model cu_scene cu_ecs PkgConfig::CJSON)
if(TARGET test_blend_bake)
  target_compile_definitions(test_blend_bake PRIVATE CU_BLEND_TEST_BAKE=1)
endif()
list(APPEND CU_APP_SOURCES app/cmd_inspect.c app/bench_blend.c)
if(CUMULUS_TESTS)
  # The same executable, only its inspect_cli case, with the cumulus binary to run.
  add_test(NAME test_inspect_cli COMMAND test_blend inspect_cli WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(test_inspect_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>" TIMEOUT 60)
  set_tests_properties(test_inspect_cli PROPERTIES SKIP_RETURN_CODE ${CU_TEST_SKIP_STATUS})
endif()
