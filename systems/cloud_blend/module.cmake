# Run-time view selection, triple-layer blend, under layer, billboard adjustment (docs/contract.md §5,
# paper §6.2–6.3), `cumulus inspect` and `cumulus bench blend`.
add_library(cu_cloud_blend STATIC
  systems/cloud_blend/blend.c
  systems/cloud_blend/blend_scene.c
  systems/cloud_blend/blend_system.c)
cu_module_include(cu_cloud_blend systems/cloud_blend)
target_link_libraries(cu_cloud_blend PUBLIC cu_ecs cu_scene cu_core m PRIVATE cu_cloud_model)
# (its "baked" case checks the blend against cloud_bake's ring/under view placement)
cu_add_test(test_blend SOURCES tests/unit/test_blend.c
  LIBS cu_cloud_blend cu_cloud_bake cu_cloud_model PkgConfig::CJSON)
if(CUMULUS_TESTS)
  # The same executable, only its "baked" case.
  add_test(NAME test_blend_bake COMMAND test_blend baked WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(test_blend_bake PROPERTIES TIMEOUT 300)
  # The same executable, only its inspect_cli case, with the cumulus binary to run.
  add_test(NAME test_inspect_cli COMMAND test_blend inspect_cli WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(test_inspect_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>" TIMEOUT 60)
  set_tests_properties(test_inspect_cli PROPERTIES SKIP_RETURN_CODE ${CU_TEST_SKIP_STATUS})
endif()
