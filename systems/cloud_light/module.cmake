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
  # The light-model sweep of docs/light.md §10 at its CI size (--quick: a few seconds, 16 views;
  # measured views 0.036, flux 0.402 mean |log|; 0.045 is a factor of 1.25, and fails for the
  # tallies along one direction per view, 0.048).
  find_program(CU_PYTHON3_LIGHT python3)
  if(CU_PYTHON3_LIGHT)
    add_test(NAME test_light_sweep_quick
             COMMAND ${CU_PYTHON3_LIGHT} ${CMAKE_SOURCE_DIR}/tools/light_sweep.py $<TARGET_FILE:cumulus> --quick
                     --models flux,views --out ${CMAKE_BINARY_DIR}/test-tmp/light_sweep_quick --check views=0.045
                     --beats views,flux
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(test_light_sweep_quick PROPERTIES TIMEOUT 600)
    # The optically thick castle (β = 5/m, docs/light.md §10 "Optically thick clouds") at the quick
    # size (64×48, 32-spp references, bake views of 64 px): measured (session 8, the skin tallies)
    # mean |log| 0.099 (0.87 before the thick treatment); per view 0° ×1.03, 30° ×1.31, 60° ×1.29,
    # 90° ×0.87, 120° ×1.02, 150° ×1.02, 180° ×1.02, below ×1.05. The bounds: the mean 0.14; 0°,
    # 90°–180° within ±25 % (0.223), the sun's side (120°–180°) within ±6 % (0.06). 30° and 60° are
    # past 0.223 here only (at 96×72 against 256 spp they are ×1.13 and ×1.11), and the
    # 32-spp reference's own noise is largest toward the sun, so they are not held at this size.
    add_test(NAME test_light_thick_quick
             COMMAND ${CU_PYTHON3_LIGHT} ${CMAKE_SOURCE_DIR}/tools/light_sweep.py $<TARGET_FILE:cumulus> --quick --beta5
                     --models views --out ${CMAKE_BINARY_DIR}/test-tmp/light_thick_quick --check views=0.14
                     --worst views:0+90+120+150+180+below=0.223 --worst views:120+150+180=0.06
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(test_light_thick_quick PROPERTIES TIMEOUT 1500)
    # The same castle at the sweep's size against 256-spp references: every one of the eight views
    # within ±25 % (#20's thick case; docs/light.md §10 session 8 measured |log| 0.002–0.123, the
    # worst at 30°). Minutes: the references, then about 40 s of light. Only with CUMULUS_HEAVY_TESTS.
    if(CUMULUS_HEAVY_TESTS)
      add_test(NAME test_light_thick_full
               COMMAND ${CU_PYTHON3_LIGHT} ${CMAKE_SOURCE_DIR}/tools/light_sweep.py $<TARGET_FILE:cumulus> --beta5
                       --models views --spp 256 --out ${CMAKE_BINARY_DIR}/test-tmp/light_thick_full
                       --worst views:0+30+60+90+120+150+180+below=0.223
               WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
      set_tests_properties(test_light_thick_full PROPERTIES TIMEOUT 3600)
    endif()
  endif()
endif()
