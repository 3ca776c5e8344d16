/* test_fuzz_regressions.c — every fuzz input worth keeping, replayed under the ordinary test build.
 *
 * "Every crash becomes a regression test" (docs/reliability.md). The fuzzers (tests/fuzz/fuzz_<target>.c)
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

#include "core/image.h"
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
            CHECK_MSG(st >= 0 && st <= 3, "%s: status %d is not an exit code of docs/contract.md §6.3", path, st);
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

/* Stored compact layers (core/texenc.h): the seeds are packed layers (1×1, 5×3, 64×64 of both
 * formats), which must parse; anything else is refused, never a crash. */
TEST(fuzz_regressions, texenc) {
    int ok = 0;
    CHECK(replay_target("texenc", cu_fuzz_texenc, &ok) >= 6);
    CHECK(ok >= 6);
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
 * (systems/scene/scene_io.c, load_text). The text must be quoted only up to the end. */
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

/* The runtime's PNG reader refuses the hostile PNGs of tests/fuzz/regressions/png/ before
 * stb_image decodes them (core/image.h, cu_png_check), with a message naming the file, and keeps
 * reading ordinary ones (every seed of the corpus decodes). Without the check stb reserved what an
 * IDAT header claims (idat_claims_2gib.png) and inflated the 261 kB zlib bomb to 256 MiB for an
 * 8x2 image (measured: 264 MB peak RSS, 2.7 s, docs/reliability.md). */
TEST(fuzz_regressions, png_reader_refuses_hostile_files_before_decoding) {
    static const struct { const char *file, *why; } bad[] = {
        {"idat_claims_2gib.png", "claims 2147483632 bytes, more than the file holds"},
        {"zlib_bomb_8x2_inflates_to_256mib.png", "for a 8x2 image of 66 bytes unfiltered: more than any encoder writes"},
        {"crash-06253b6c63675247d69a1c4c854b1c7b4b095949.png", "the file ends inside a chunk header (no IEND)"},
        {"zlib_bomb_512x512_inflates_to_64mib.png",
         "the image data inflates to more than 1053184 bytes, for a 512x512 image of 1049088 bytes unfiltered"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        char path[1024];
        snprintf(path, sizeof path, "%s/tests/fuzz/regressions/png/%s", CUMULUS_SOURCE_DIR, bad[i].file);
        cu_image img = {0};
        cu_error err = {0};
        CHECK_EQ_INT(cu_image_read_png(&img, path, &err), CU_EXIT_INPUT);
        CHECK_MSG(strstr(err.msg, path) == err.msg && strstr(err.msg, "refused PNG") && strstr(err.msg, bad[i].why),
                  "%s: %s", bad[i].file, err.msg);
        CHECK(img.rgba == NULL);
    }
    /* limits of the header */
    static const uint8_t big[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13, 'I', 'H', 'D', 'R',
                                  0, 0, 0x40, 0x01, 0, 0, 0, 1, 8, 6, 0, 0, 0, 0, 0, 0, 0};
    int w, h;
    char why[256];
    CHECK_EQ_INT(cu_png_check(big, sizeof big, &w, &h, NULL, why, sizeof why), CU_EXIT_INPUT);
    CHECK_MSG(strstr(why, "16385x1 pixels: each side must be in [1, 16384]"), "%s", why);
    uint8_t many[sizeof big];
    memcpy(many, big, sizeof big);
    many[18] = 0x30; /* 12288 x 12288 */
    many[19] = 0;
    many[22] = 0x30;
    many[23] = 0;
    CHECK_EQ_INT(cu_png_check(many, sizeof many, &w, &h, NULL, why, sizeof why), CU_EXIT_INPUT);
    CHECK_MSG(strstr(why, "12288x12288 is more than the limit of 67108864 pixels"), "%s", why);
    /* every seed and every golden image still reads (stb's encoder, Python's zlib with stored,
     * fixed and dynamic blocks, Adam7, palettes, 1 to 16 bits) */
    int read_ok = 0;
    for (int pass = 0; pass < 2; pass++) {
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/%s", CUMULUS_SOURCE_DIR, pass ? "assets/goldens" : "tests/fuzz/corpus/png");
    DIR *d = opendir(dir);
    struct dirent *de;
    while (d && (de = readdir(d))) {
        size_t nl = strlen(de->d_name);
        if (de->d_name[0] == '.' || nl < 4 || strcmp(de->d_name + nl - 4, ".png") != 0) continue;
        char path[2048];
        snprintf(path, sizeof path, "%s/%s", dir, de->d_name);
        cu_image img = {0};
        cu_error err = {0};
        cu_status st = cu_image_read_png(&img, path, &err);
        CHECK_MSG(st == 0, "seed %s: %s", de->d_name, err.msg);
        if (!st) read_ok++;
        cu_image_free(&img);
    }
    if (d) closedir(d);
    }
    CHECK_MSG(read_ok >= 14, "%d seeds and goldens read", read_ok);
}

TEST(fuzz_regressions, edit_script) {
    int ok = 0;
    CHECK(replay_target("edit_script", cu_fuzz_edit_script, &ok) > 0);
    CHECK(ok >= 4); /* the editor's own test scripts */
}
