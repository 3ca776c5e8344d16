/* test_harness.c — cases for the harness itself (tests/test.h, tests/test_main.c).
 *
 * tests/test_harness.cmake runs this executable with filters and checks its exit status and its
 * closing line: a filter that matches nothing exits 2 naming the filter; a run whose cases all
 * skipped exits CU_TEST_SKIP_STATUS; a check that failed wins over a skip; more cases than the
 * old fixed table held (1024) all run. The plain run (every case) passes with one skip.
 */
#include <stdlib.h>

#include "tests/test.h"

TEST(harness, runs) { CHECK_EQ_INT(1 + 1, 2); }

TEST(harness, skips) { SKIP("skipping on purpose: the harness reports this case as skipped"); }

/* A failure before the skip: the case counts as failed. Without the variable it only skips, so
 * the plain run of this executable passes. */
TEST(harness, fail_then_skip) {
    if (!getenv("CU_TEST_HARNESS_FAIL")) SKIP("CU_TEST_HARNESS_FAIL not set");
    CHECK_MSG(0, "failing on purpose (CU_TEST_HARNESS_FAIL is set)");
    SKIP("a skip after a failed check does not hide it");
}

/* More registrations than the table used to hold; the runner must run every one. */
enum { MANY = 1100 };
static int g_many_runs;
static void many_case(void) { g_many_runs++; }
static void many_count(void) { CHECK_EQ_INT(g_many_runs, MANY); }

__attribute__((constructor)) static void many_reg(void) {
    static char names[MANY][16];
    for (int i = 0; i < MANY; i++) {
        snprintf(names[i], sizeof names[i], "case_%04d", i);
        cu_test_register("many", names[i], many_case);
    }
    cu_test_register("many", "zz_all_ran", many_count); /* registered last: runs after them */
}
