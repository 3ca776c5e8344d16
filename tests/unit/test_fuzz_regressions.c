/* test_fuzz_regressions.c — every fuzz input worth keeping, replayed under the ordinary test build.
 *
 * Issue 13: "every crash becomes a regression test". The fuzzers (tests/fuzz/fuzz_<target>.c)
 * and this test call the same entry points (tests/fuzz/fuzz_entry.c), so a file the fuzzer saved
 * as a crash reproduces here, under ASan+UBSan in `make test`, without libFuzzer or clang. Each
 * case replays tests/fuzz/regressions/<target>/ (crashes found and fixed) and
 * tests/fuzz/corpus/<target>/ (the seeds). A crash, sanitizer report or leak is the failure; the
 * parsers' verdicts are checked only where the answer is known (seeds that are valid files must
 * still load, a few regressions must give their exact message).
 */
#include <dirent.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/log.h"
#include "core/util.h"
#include "scene/scene.h"
#include "tests/fuzz/fuzz_entry.h"
#include "tests/test.h"

typedef int (*entry_fn)(const uint8_t *, size_t);

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

/* Replay every regular file of dir through fn; returns how many were replayed. When
 * accepted/rejected are given, counts the verdicts. */
static int replay_dir(const char *dir, entry_fn fn, int *accepted) {
    DIR *d = opendir(dir);
    if (!d) return 0;
    char *names[4096];
    int n = 0;
    struct dirent *de;
    while ((de = readdir(d)) && n < 4096) {
        if (de->d_name[0] == '.') continue;
        names[n++] = strdup(de->d_name);
    }
    closedir(d);
    qsort(names, (size_t)n, sizeof names[0], cmp_str); /* same order every run */
    int ran = 0;
    for (int i = 0; i < n; i++) {
        char path[1024];
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        size_t len = 0;
        cu_error err = {0};
        char *buf = cu_read_file(path, &len, (size_t)64 << 20, &err);
        CHECK_MSG(buf != NULL, "%s: unreadable: %s", path, err.msg);
        if (buf) {
            int st = fn((const uint8_t *)buf, len);
            CHECK_MSG(st >= 0 && st <= 3, "%s: status %d is not an exit code of SPEC §6", path, st);
            if (accepted && st == 0) (*accepted)++;
            free(buf);
            ran++;
        }
        free(names[i]);
    }
    return ran;
}

static int replay_target(const char *target, entry_fn fn, int *accepted) {
    char dir[1024];
    int ran = 0;
    cu_log_set_level(CU_LOG_ERROR);
    snprintf(dir, sizeof dir, "%s/tests/fuzz/regressions/%s", CUMULUS_SOURCE_DIR, target);
    ran += replay_dir(dir, fn, NULL);
    snprintf(dir, sizeof dir, "%s/tests/fuzz/corpus/%s", CUMULUS_SOURCE_DIR, target);
    ran += replay_dir(dir, fn, accepted);
    cu_log_set_level(CU_LOG_INFO);
    fprintf(stderr, "  %s: %d inputs replayed\n", target, ran);
    return ran;
}

TEST(fuzz_regressions, scene) {
    int ok = 0;
    CHECK(replay_target("scene", cu_fuzz_scene, &ok) > 0);
    CHECK(ok >= 4); /* the four shipped scenes of assets/scenes at least */
}

TEST(fuzz_regressions, pfm) {
    int ok = 0;
    CHECK(replay_target("pfm", cu_fuzz_pfm, &ok) > 0);
    CHECK(ok >= 3);
}

TEST(fuzz_regressions, png) {
    int ok = 0;
    CHECK(replay_target("png", cu_fuzz_png, &ok) > 0);
    CHECK(ok >= 5);
}

TEST(fuzz_regressions, cache_record) {
    int ok = 0;
    CHECK(replay_target("cache_record", cu_fuzz_cache_record, &ok) > 0);
    CHECK(ok >= 1);
}

TEST(fuzz_regressions, script) {
#ifdef CU_FUZZ_HAVE_SCRIPT
    int ok = 0;
    CHECK(replay_target("script", cu_fuzz_script, &ok) > 0);
    CHECK(ok >= 1);
#endif
}

/* Found by fuzz_scene in its first seconds (2026-12-12): a syntax error within 12 bytes of the end
 * of a buffer that has no terminating NUL made the message's "near '%.12s'" read past the end
 * (engine/scene/scene_io.c, load_text). The text must be quoted only up to the end. */
TEST(fuzz_regressions, scene_syntax_error_at_end_quotes_inside_buffer) {
    const char src[] = "{\"version\": 1, \"camera\": {\"look\": [100, 10, 0b}}";
    size_t len = sizeof src - 1;
    char *text = malloc(len); /* exactly len bytes: no NUL after the text */
    memcpy(text, src, len);
    cu_scene s;
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(&s, text, len, "tail.json", &err);
    CHECK_EQ_INT(st, CU_EXIT_INPUT);
    CHECK_MSG(strstr(err.msg, "tail.json:1:") && strstr(err.msg, "JSON syntax error near 'b}}'"), "msg: %s",
              err.msg);
    free(text);
}

/* Deeply nested input must be refused by the depth check before any recursive parser runs. */
TEST(fuzz_regressions, deep_nesting_is_refused_by_every_json_reader) {
    size_t n = 100000;
    uint8_t *buf = malloc(2 * n);
    memset(buf, '[', n);
    memset(buf + n, ']', n);
    CHECK_EQ_INT(cu_fuzz_scene(buf, 2 * n), CU_EXIT_INPUT);
    CHECK_EQ_INT(cu_fuzz_cache_record(buf, 2 * n), CU_EXIT_INPUT);
#ifdef CU_FUZZ_HAVE_SCRIPT
    CHECK_EQ_INT(cu_fuzz_script(buf, 2 * n), CU_EXIT_INPUT);
#endif
    free(buf);
}
