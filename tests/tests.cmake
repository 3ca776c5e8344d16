# Tests of engine/core; every module's own tests are declared in its module.cmake.
cu_add_test(test_core SOURCES tests/test_core.c)
