# Tests of engine/core; every module's own tests are declared in its module.cmake.
cu_add_test(test_core SOURCES tests/test_core.c)

# The layer order of the includes and one compilation per source (tests/layering.cmake reads
# this build's compile_commands.json).
add_test(NAME test_layering
         COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DBUILD=${CMAKE_BINARY_DIR}
                 -P ${CMAKE_SOURCE_DIR}/tests/layering.cmake)
set_tests_properties(test_layering PROPERTIES TIMEOUT 120)
