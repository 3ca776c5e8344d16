# report — error against run time (docs/accuracy.md): metrics, sweeps, CSV/SVG/HTML writers, `cumulus report`,
# and the numerical stability matrix (tests/stability).
add_library(cu_report STATIC
  systems/report/report_metrics.c
  systems/report/report_light.c
  systems/report/report_plot.c
  systems/report/report_sweep.c)
cu_module_include(cu_report systems/report)
target_link_libraries(cu_report PUBLIC cu_scene cu_core m PRIVATE cu_reference cu_cloud_bake cu_cloud_blend cu_cloud_model)
cu_add_test(test_stability SOURCES tests/stability/test_stability.c
  LIBS cu_billboard cu_cloud_blend cu_cloud_bake cu_cloud_light cu_cloud_model cu_terrain cu_scene cu_ecs cu_jobs PkgConfig::CJSON
  LABELS stability TIMEOUT 300)
cu_add_test(test_report SOURCES tests/unit/test_report.c
  LIBS cu_report cu_reference cu_cloud_bake cu_cloud_blend cu_cloud_light cu_cloud_model cu_scene cu_ecs PkgConfig::CJSON TIMEOUT 60)
if(CUMULUS_TESTS)
  # The same executable, only its quick_cli case: `cumulus report --quick` end to end.
  add_dependencies(test_report cumulus)
  add_test(NAME test_report_quick COMMAND test_report quick_cli WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(test_report_quick PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>" TIMEOUT 120)
  set_tests_properties(test_report_quick PROPERTIES SKIP_RETURN_CODE ${CU_TEST_SKIP_STATUS})
endif()
# The light-model sweep (`cumulus report --light-sweep`, docs/accuracy.md "Light models"): in process
# (structure, 1 vs 2 threads, known cases, bad lists) and, as test_report_light_quick, the CLI's --quick.
cu_add_test(test_report_light SOURCES tests/unit/test_report_light.c
  LIBS cu_report cu_scene PkgConfig::CJSON TIMEOUT 120)
if(CUMULUS_TESTS)
  add_dependencies(test_report_light cumulus)
  add_test(NAME test_report_light_quick COMMAND test_report_light quick_cli WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(test_report_light_quick PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>" TIMEOUT 120)
  set_tests_properties(test_report_light_quick PROPERTIES SKIP_RETURN_CODE ${CU_TEST_SKIP_STATUS})
endif()
