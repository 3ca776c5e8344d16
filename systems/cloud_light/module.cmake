add_library(cu_cloud_light STATIC
  systems/cloud_light/phase.c
  systems/cloud_light/pattern.c
  systems/cloud_light/photons.c
  systems/cloud_light/light.c)
cu_module_include(cu_cloud_light systems/cloud_light)
target_link_libraries(cu_cloud_light PUBLIC cu_cloud_model cu_scene cu_core m)
cu_add_test(test_phase SOURCES tests/unit/test_phase.c LIBS cu_cloud_light)
cu_add_test(test_light SOURCES tests/unit/test_light.c LIBS cu_cloud_light cu_cloud_model)
cu_add_test(test_light_pattern SOURCES tests/unit/test_light_pattern.c LIBS cu_cloud_light)
cu_add_test(test_light_photons SOURCES tests/unit/test_light_photons.c LIBS cu_cloud_light)
cu_add_test(test_light_peak SOURCES tests/unit/test_light_peak.c LIBS cu_cloud_light)
# Against the reference path tracer (systems/reference): a few seconds at the default size.
cu_add_test(test_light_vs_reference SOURCES tests/unit/test_light_vs_reference.c
  LIBS cu_cloud_light cu_cloud_model cu_reference TIMEOUT 120)
# The light options beyond the paper, docs/contract.md §3.8 against the reference, through the CLI (docs/light.md §8).
cu_add_test(test_light_beyond SOURCES tests/unit/test_light_beyond.c TIMEOUT 300)
if(CUMULUS_TESTS)
  add_dependencies(test_light_beyond cumulus)
  set_tests_properties(test_light_beyond PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
endif()
