/* test_main.c — runner for tests/test.h. */
#include "tests/test.h"

#include <errno.h>
#include <libgen.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <stb_image.h>

#include "core/image.h"
#include "core/log.h"
#include "core/util.h"

typedef struct test_case { const char *suite, *name; cu_test_fn fn; } test_case;
static test_case *g_cases; /* grows: every registered case runs, however many a binary holds */
static int g_ncases, g_cap_cases;
int cu_test_failures_in_case;
static int g_skipped_in_case;
static const char *g_current;

/* Called from constructors, before main: a failure here can only stop the executable. */
void cu_test_register(const char *suite, const char *name, cu_test_fn fn) {
    if (g_ncases == g_cap_cases) {
        int cap = g_cap_cases ? 2 * g_cap_cases : 256;
        test_case *c = realloc(g_cases, (size_t)cap * sizeof *c);
        if (!c) {
            fprintf(stderr, "test harness: out of memory registering case %s_%s\n", suite, name);
            exit(1);
        }
        g_cases = c;
        g_cap_cases = cap;
    }
    g_cases[g_ncases++] = (test_case){suite, name, fn};
}

void cu_test_fail(const char *file, int line, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "%s:%d: [%s] FAIL: ", file, line, g_current ? g_current : "?");
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    cu_test_failures_in_case++;
}

void cu_test_skip(const char *file, int line, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "%s:%d: [%s] SKIP: ", file, line, g_current ? g_current : "?");
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    g_skipped_in_case = 1;
}

static char *g_cap;
static size_t g_cap_len, g_cap_cap;

static void capture_sink(cu_log_level level, const char *tag, const char *msg, void *user) {
    (void)level;
    (void)user;
    size_t need = strlen(tag) + strlen(msg) + 4;
    if (g_cap_len + need + 1 > g_cap_cap) {
        g_cap_cap = (g_cap_len + need + 1) * 2;
        g_cap = realloc(g_cap, g_cap_cap);
    }
    g_cap_len += (size_t)sprintf(g_cap + g_cap_len, "%s: %s\n", tag, msg);
}

void cu_test_capture_begin(void) {
    g_cap_len = 0;
    if (!g_cap) {
        g_cap_cap = 4096;
        g_cap = malloc(g_cap_cap);
    }
    g_cap[0] = 0;
    cu_log_set_sink(capture_sink, NULL);
}

const char *cu_test_capture_text(void) { return g_cap ? g_cap : ""; }

void cu_test_capture_end(void) { cu_log_set_sink(NULL, NULL); }

const char *cu_test_tmpdir(void) {
    static char dir[512];
    if (!dir[0]) {
        snprintf(dir, sizeof dir, "test-tmp/%ld", (long)getpid());
        cu_mkdirs(dir, NULL);
    }
    return dir;
}

void cu_test_scratch(char *dst, size_t cap, const char *name) {
    snprintf(dst, cap, "%s/%s", cu_test_tmpdir(), name);
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dst);
    CHECK(system(cmd) == 0);
}

const char *cu_test_cumulus_bin(void) {
    const char *b = getenv("CUMULUS_BIN");
    return b && *b ? b : "./cumulus";
}

int cu_test_run_cumulus(const char *args, char **out, char **err) {
    static int seq;
    char cmd[8192], fo[600], fe[600];
    seq++;
    snprintf(fo, sizeof fo, "%s/run%d_stdout.txt", cu_test_tmpdir(), seq);
    snprintf(fe, sizeof fe, "%s/run%d_stderr.txt", cu_test_tmpdir(), seq);
    snprintf(cmd, sizeof cmd, "%s %s >%s 2>%s", cu_test_cumulus_bin(), args, fo, fe);
    int st = system(cmd);
    if (out) *out = cu_read_file(fo, NULL, 0, NULL);
    if (err) *err = cu_read_file(fe, NULL, 0, NULL);
    if (st == -1 || !WIFEXITED(st)) return -1;
    return WEXITSTATUS(st);
}

void cu_test_check_golden(const char *name, const unsigned char *px, int W, int H) {
    char out[600], golden[600];
    cu_error err = {0};
    snprintf(out, sizeof out, "%s/%s", cu_test_tmpdir(), name);
    cu_png_write_rgba8(out, W, H, 4, px, &err);
    snprintf(golden, sizeof golden, "%s/assets/goldens/%s", CUMULUS_SOURCE_DIR, name);
    const char *upd = getenv("CUMULUS_UPDATE_GOLDENS");
    if (upd && *upd == '1') {
        CHECK(cu_png_write_rgba8(golden, W, H, 4, px, &err) == 0);
        CHECK_MSG(0, "golden rewritten: %s (unset CUMULUS_UPDATE_GOLDENS to compare)", golden);
        return;
    }
    int gw = 0, gh = 0, gn = 0;
    unsigned char *gp = stbi_load(golden, &gw, &gh, &gn, 4);
    CHECK_MSG(gp != NULL, "golden %s: %s", golden, gp ? "" : stbi_failure_reason());
    if (!gp) return;
    if (gw != W || gh != H) {
        CHECK_MSG(0, "golden %s is %dx%d, expected %dx%d", golden, gw, gh, W, H);
    } else {
        double sum = 0;
        int over = 0, maxd = 0;
        for (int i = 0; i < W * H * 4; i++) {
            if (i % 4 == 3) continue;
            int d = abs((int)px[i] - (int)gp[i]);
            sum += d;
            if (d > 8) over++;
            if (d > maxd) maxd = d;
        }
        double mean = sum / (W * H * 3);
        printf("golden %s: mean |diff| %.4f/255, max %d/255, %d values > 8/255 (frame: %s)\n", name, mean, maxd,
               over, out);
        CHECK_MSG(mean <= 1.0, "%s: mean |diff| %.3f/255 > 1/255 (frame: %s)", name, mean, out);
        CHECK_MSG(over <= W * H * 3 / 200, "%s: %d channel values differ by > 8/255 (frame: %s)", name, over, out);
    }
    stbi_image_free(gp);
}

int main(int argc, char **argv) {
    const char *filter = argc > 1 ? argv[1] : NULL;
    int failed = 0, skipped = 0, ran = 0;
    char full[256];
    for (int i = 0; i < g_ncases; i++) {
        snprintf(full, sizeof full, "%s_%s", g_cases[i].suite, g_cases[i].name);
        if (filter && !strstr(full, filter)) continue;
        g_current = full;
        cu_test_failures_in_case = 0;
        g_skipped_in_case = 0;
        double t0 = cu_wall_seconds();
        g_cases[i].fn();
        ran++;
        const char *verdict = "ok  ";
        if (cu_test_failures_in_case) {
            failed++;
            verdict = "FAIL";
        } else if (g_skipped_in_case) {
            skipped++;
            verdict = "skip";
        }
        fprintf(stderr, "%s %s (%.2fs)\n", verdict, full, cu_wall_seconds() - t0);
    }
    g_current = NULL;
    free(g_cap);
    free(g_cases);
    if (!ran) {
        if (filter)
            fprintf(stderr, "no case matches the filter \"%s\": 0 cases run\n", filter);
        else
            fprintf(stderr, "no case registered: 0 cases run\n");
        return 2;
    }
    fprintf(stderr, "%d/%d cases passed, %d skipped\n", ran - failed - skipped, ran, skipped);
    if (failed) return 1;
    return skipped == ran ? CU_TEST_SKIP_STATUS : 0;
}

void cu_test_sleep_ms(double ms) {
    struct timespec ts = {(time_t)(ms / 1000), (long)(((long long)(ms * 1e6)) % 1000000000LL)};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

void cu_test_helper_path(const char *env, const char *name, char *dst, size_t cap) {
    const char *v = env ? getenv(env) : NULL;
    if (v && *v) {
        snprintf(dst, cap, "%s", v);
        return;
    }
    char self[2048];
    ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
    self[n > 0 ? n : 0] = 0;
    snprintf(dst, cap, "%s/%s", dirname(self), name);
}
