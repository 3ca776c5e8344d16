# Tests of engine/core; every module's own tests are declared in its module.cmake.
cu_add_test(test_core SOURCES tests/test_core.c)

# The layer order of the includes and one compilation per source (tests/layering.cmake reads
# this build's compile_commands.json).
add_test(NAME test_layering
         COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DBUILD=${CMAKE_BINARY_DIR}
                 -P ${CMAKE_SOURCE_DIR}/tests/layering.cmake)
set_tests_properties(test_layering PROPERTIES TIMEOUT 120)

# The harness itself: the runner's exit status for a filter matching nothing, all cases skipped,
# a failure after a skip, and more cases than a fixed table would hold (tests/test_harness.cmake).
cu_add_test(test_harness SOURCES tests/test_harness.c TIMEOUT 60)
if(CUMULUS_TESTS)
  foreach(c no_match skip fail grow)
    add_test(NAME test_harness_${c}
             COMMAND ${CMAKE_COMMAND} -DBIN=$<TARGET_FILE:test_harness> -DSKIP_STATUS=${CU_TEST_SKIP_STATUS}
                     -DCASE=${c} -P ${CMAKE_SOURCE_DIR}/tests/test_harness.cmake)
    set_tests_properties(test_harness_${c} PROPERTIES TIMEOUT 60)
  endforeach()
endif()
