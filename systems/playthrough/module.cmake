# playthrough — scripted, headless, deterministic playthroughs (docs/playthrough.md): the script format
# (docs/playthrough.md), the runner over a small host interface, JUnit output, and the commands
# `cumulus play` and `cumulus demo` (the main job). The default flyover script is embedded into
# the binary (like the default scene) so `cumulus` alone needs no files.
set(CU_PLAY_FLYOVER_C ${CMAKE_BINARY_DIR}/generated/play_flyover_json.c)
add_custom_command(
  OUTPUT ${CU_PLAY_FLYOVER_C}
  COMMAND ${CMAKE_COMMAND} -DIN=${CMAKE_SOURCE_DIR}/assets/scripts/flyover.json -DOUT=${CU_PLAY_FLYOVER_C}
          -DSYMBOL=cu_play_flyover_json -P ${CMAKE_SOURCE_DIR}/systems/scene/embed_scene.cmake
  DEPENDS ${CMAKE_SOURCE_DIR}/assets/scripts/flyover.json ${CMAKE_SOURCE_DIR}/systems/scene/embed_scene.cmake
  COMMENT "Embedding assets/scripts/flyover.json"
  VERBATIM)

add_library(cu_playthrough STATIC
  systems/playthrough/script.c
  systems/playthrough/play.c
  systems/playthrough/junit.c
  systems/playthrough/play_plan.c
  ${CU_PLAY_FLYOVER_C})
cu_module_include(cu_playthrough systems/playthrough)
target_link_libraries(cu_playthrough PUBLIC cu_plan cu_scene cu_doc cu_core m)

cu_add_test(test_play SOURCES tests/unit/test_play.c
  LIBS cu_playthrough cu_cloud_model PkgConfig::CJSON LABELS play TIMEOUT 120)

# The command line as CI calls it, and every shipped script. A script whose only failures are
# assertions that need clouds, in a build where no cloud is drawn (the issue-6 runtime not wired),
# exits 1 and says "only unavailable assertions failed": ctest shows it as skipped, not passed.
if(CUMULUS_GL)
cu_add_test(test_play_cli SOURCES tests/unit/test_play_cli.c LABELS play TIMEOUT 300)
endif()
if(CUMULUS_TESTS AND CUMULUS_GL)
  add_dependencies(test_play_cli cumulus)
  set_tests_properties(test_play_cli PROPERTIES ENVIRONMENT "CUMULUS_BIN=$<TARGET_FILE:cumulus>")
  foreach(s circle under sun edit valley flyover day)
    add_test(NAME play_${s}
             COMMAND cumulus play ${CMAKE_SOURCE_DIR}/assets/scripts/${s}.json --out ${CMAKE_BINARY_DIR}/play-out/${s}
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(play_${s} PROPERTIES LABELS play TIMEOUT 600
                         SKIP_REGULAR_EXPRESSION "only unavailable assertions failed")
  endforeach()
  # day.json runs in real time: its lighting-lag bound measures how fast relights keep up, so it
  # runs alone, not beside another test taking the same two cores (docs/time_of_day.md §5)
  set_tests_properties(play_day PROPERTIES RUN_SERIAL TRUE)
endif()
