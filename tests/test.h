/* test.h — a tiny test harness: TEST(suite, case) registers a case; CHECK* record failures;
 * SKIP(...) ends a case that cannot run here (no CUMULUS_BIN, no display) as skipped.
 *
 * Each test executable links tests/test_main.c, which runs every registered case (or those
 * whose "suite_case" name contains argv[1]). Exit status: 1 when any check failed; 2 when the
 * filter matches no case (a renamed case must not leave a ctest entry running nothing);
 * CU_TEST_SKIP_STATUS when every selected case skipped (cu_add_test declares it as ctest's
 * SKIP_RETURN_CODE, so ctest reports "Skipped", never "Passed"); else 0. A case that fails a
 * check before or after skipping counts as failed. Each case owns whatever world it builds.
 * cu_test_capture_* hooks the engine log so tests can assert on exact messages.
 */
#ifndef CU_TEST_H
#define CU_TEST_H

#include <math.h>
#include <stdio.h>

typedef void (*cu_test_fn)(void);
void cu_test_register(const char *suite, const char *name, cu_test_fn fn);
void cu_test_fail(const char *file, int line, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
void cu_test_skip(const char *file, int line, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
extern int cu_test_failures_in_case;

/* The exit status of a test executable whose selected cases all skipped (the automake value;
 * CMakeLists.txt sets the same number as CU_TEST_SKIP_STATUS). */
#define CU_TEST_SKIP_STATUS 77

#define TEST(suite, name)                                                              \
    static void suite##_##name(void);                                                  \
    __attribute__((constructor)) static void suite##_##name##_reg(void) {              \
        cu_test_register(#suite, #name, suite##_##name);                               \
    }                                                                                  \
    static void suite##_##name(void)

/* Record why the current case cannot run here and leave it. */
#define SKIP(...)                                                                      \
    do { cu_test_skip(__FILE__, __LINE__, __VA_ARGS__); return; } while (0)

#define CHECK(cond)                                                                    \
    do { if (!(cond)) cu_test_fail(__FILE__, __LINE__, "CHECK(%s)", #cond); } while (0)
#define CHECK_MSG(cond, ...)                                                           \
    do { if (!(cond)) cu_test_fail(__FILE__, __LINE__, __VA_ARGS__); } while (0)
#define CHECK_EQ_INT(a, b)                                                             \
    do { long long _a = (long long)(a), _b = (long long)(b);                          \
         if (_a != _b) cu_test_fail(__FILE__, __LINE__, "%s == %s: %lld != %lld", #a, #b, _a, _b); } while (0)
#define CHECK_NEAR(a, b, tol)                                                          \
    do { double _a = (double)(a), _b = (double)(b), _t = (double)(tol);               \
         if (!(fabs(_a - _b) <= _t)) cu_test_fail(__FILE__, __LINE__, "%s ~ %s: %.9g vs %.9g (tol %.3g)", #a, #b, _a, _b, _t); } while (0)
#define CHECK_STR(a, b)                                                                \
    do { const char *_a = (a), *_b = (b);                                              \
         if (!_a || !_b || strcmp(_a, _b) != 0) cu_test_fail(__FILE__, __LINE__, "%s == %s: \"%s\" vs \"%s\"", #a, #b, _a ? _a : "(null)", _b ? _b : "(null)"); } while (0)

/* Log capture: every message logged while capturing is appended as "TAG: msg\n". */
void cu_test_capture_begin(void);
const char *cu_test_capture_text(void); /* valid until the next begin/end */
void cu_test_capture_end(void);

/* The cumulus binary under test: $CUMULUS_BIN, else ./cumulus (ctest runs in the build tree). */
const char *cu_test_cumulus_bin(void);
/* Run `cumulus ARGS` through the shell with stdout and stderr captured into the scratch
 * directory; *out / *err (either may be NULL) get malloc'd copies. Returns the exit status, or
 * -1 when the process ended on a signal (docs/contract.md §6.3: never a signal). */
int cu_test_run_cumulus(const char *args, char **out, char **err);

/* Compare an 8-bit RGBA frame with assets/goldens/NAME: passes when the mean |diff| over RGB is
 * ≤ 1/255 and at most 0.5 % of the values differ by more than 8/255 (room for other drivers'
 * edge pixels and pow/exp rounding; llvmpipe here reproduces its goldens exactly). The frame is
 * also written to the scratch directory. With CUMULUS_UPDATE_GOLDENS=1 the golden is rewritten
 * instead and the check fails, so an update is never silent. */
void cu_test_check_golden(const char *name, const unsigned char *px, int w, int h);

/* Path of a scratch directory for this test executable (created on first use). */
const char *cu_test_tmpdir(void);

/* dst = cu_test_tmpdir()/name, removed with everything in it (a failed removal fails the test);
 * not created. */
void cu_test_scratch(char *dst, size_t cap, const char *name);

/* Sleep ms milliseconds (resumed after signals). */
void cu_test_sleep_ms(double ms);
/* The path of a helper executable: $ENV when set, else NAME beside this test executable (ctest sets
 * the variable; a test run by hand finds the helper in the same build folder). */
void cu_test_helper_path(const char *env, const char *name, char *dst, size_t cap);

#endif
