/* test_play_cli.c — `cumulus play` and `cumulus demo` as CI calls them (docs/contract.md §6):
 * exit 2 for bad flags and scripts (file:line:col), exit 1 naming the step for a deliberately
 * broken golden and for a forced pop, byte-identical frames with 1 and 2 worker threads, JUnit
 * output, and the main job's cumulus-out/ contents. The binary comes from CUMULUS_BIN. */
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "core/image.h"
#include "core/util.h"
#include "tests/test.h"


static int run(const char *args, char **out, char **err) { return cu_test_run_cumulus(args, out, err); }

static const char *write_tmp(const char *name, const char *text) {
    static char p[8][600];
    static int k;
    char *path = p[k++ % 8];
    snprintf(path, 600, "%s/%s", cu_test_tmpdir(), name);
    cu_write_file_atomic(path, text, strlen(text), NULL);
    return path;
}

static void expect(const char *args, int code, const char *needle, const char *needle2) {
    char *out = NULL, *err = NULL;
    int rc = run(args, &out, &err);
    CHECK_MSG(rc == code, "cumulus %s: exit %d, expected %d\nstdout: %s\nstderr: %s", args, rc, code, out ? out : "",
              err ? err : "");
    if (needle) CHECK_MSG(err && strstr(err, needle), "cumulus %s: stderr lacks '%s': %s", args, needle, err ? err : "");
    if (needle2) CHECK_MSG(err && strstr(err, needle2), "cumulus %s: stderr lacks '%s': %s", args, needle2, err ? err : "");
    free(out);
    free(err);
}

#define TERRAIN CUMULUS_SOURCE_DIR "/assets/scenes/terrain_only.json"
#define SINGLE CUMULUS_SOURCE_DIR "/assets/scenes/single_cloud.json"

TEST(play_cli, bad_input_exits_2) {
    char a[2048];
    expect("play", 2, "SCRIPT: missing", NULL);
    snprintf(a, sizeof a, "play %s/assets/scripts/valley.json --bogus", CUMULUS_SOURCE_DIR);
    expect(a, 2, "--bogus: unknown flag", NULL);
    snprintf(a, sizeof a, "play %s/assets/scripts/valley.json --threads 0", CUMULUS_SOURCE_DIR);
    expect(a, 2, "--threads", NULL);
    snprintf(a, sizeof a, "play %s/nope.json", cu_test_tmpdir());
    expect(a, 2, "nope.json:1:1: cannot read the script", NULL);
    const char *bad = write_tmp("bad.json", "{\"version\": 1, \"scene\": \"default\",\n \"steps\": [{\"t\": 0, \"assert\": \"nopop\"}]}");
    snprintf(a, sizeof a, "play %s", bad);
    expect(a, 2, "bad.json:2:31: unknown assertion \"nopop\"", NULL);
    const char *badscene = write_tmp("badscene.json", "{\"version\": 1, \"scene\": \"missing_scene.json\", \"steps\": []}");
    snprintf(a, sizeof a, "play %s", badscene);
    expect(a, 2, "missing_scene.json", NULL);
}

TEST(play_cli, broken_golden_exits_1_naming_the_step) {
    char script[2048], a[2048];
    snprintf(script, sizeof script,
             "{\"version\": 1, \"name\": \"golden\", \"scene\": \"%s\", \"step\": 0.25, \"size\": [96, 54],\n"
             " \"camera\": {\"keys\": [{\"t\": 0, \"eye\": [-3000, 700, 0], \"look\": [0, 500, 0]}]},\n"
             " \"steps\": [\n"
             "  {\"t\": 0.25, \"name\": \"valley_golden\", \"assert\": \"image\", \"golden\": \"valley_golden.png\", \"max\": 0.002}]}\n",
             TERRAIN);
    const char *p = write_tmp("golden.json", script);
    snprintf(a, sizeof a, "--allow-any-path play %s --out %s/golden-out --update-goldens", p, cu_test_tmpdir());
    expect(a, 0, NULL, NULL);
    snprintf(a, sizeof a, "--allow-any-path play %s --out %s/golden-out", p, cu_test_tmpdir());
    expect(a, 0, NULL, NULL); /* the same frames again */
    /* break the golden: paint a black bar across it */
    char g[600];
    snprintf(g, sizeof g, "%s/valley_golden.png", cu_test_tmpdir());
    cu_image img;
    cu_error err = {0};
    CHECK_EQ_INT(cu_image_read_png(&img, g, &err), 0);
    for (int y = 20; y < 30; y++)
        for (int x = 0; x < img.width; x++)
            for (int c = 0; c < 3; c++) img.rgba[4 * (y * img.width + x) + c] = 0;
    CHECK_EQ_INT(cu_image_write_png(&img, g, &err), 0);
    cu_image_free(&img);
    expect(a, 1, "step 'valley_golden' (image) at ", "FAILED: expected mean abs difference <= 0.00200 against");
    char junit[700];
    snprintf(junit, sizeof junit, "%s/golden-out/junit.xml", cu_test_tmpdir());
    char *x = cu_read_file(junit, NULL, 0, NULL);
    CHECK_MSG(x && strstr(x, "<testcase classname=\"play.golden\" name=\"valley_golden\"") &&
                  strstr(x, "<failure type=\"failed\" message=\"step &apos;valley_golden&apos; (image)"),
              "%s", x ? x : "(no junit)");
    free(x);
}

TEST(play_cli, forced_pop_exits_1_naming_the_step) {
    /* a camera cut between t = 1.0 and 1.1 (two keys 0.1 s apart, 2 km apart) in a smooth pan; after
     * the cut the camera looks up at the sky, so the cut stands out against the pan over the
     * textured hills of terrain_only.json (a cut between two views of the hills alone changed the
     * frame only ~3x the pan's median) */
    char script[2048], a[2048];
    snprintf(script, sizeof script,
             "{\"version\": 1, \"name\": \"cut\", \"scene\": \"%s\", \"step\": 0.1, \"size\": [96, 54],\n"
             " \"camera\": {\"keys\": [{\"t\": 0, \"eye\": [-3000, 700, 0], \"look\": [0, 500, 0]},\n"
             "   {\"t\": 1, \"eye\": [-2950, 700, 100], \"look\": [0, 500, 0]},\n"
             "   {\"t\": 1.1, \"eye\": [1000, 900, 2500], \"look\": [0, 2500, 0]},\n"
             "   {\"t\": 2, \"eye\": [1050, 900, 2550], \"look\": [0, 2500, 0]}]},\n"
             " \"steps\": [\n"
             "  {\"t\": 0, \"name\": \"no_cut\", \"assert\": \"no_popping\", \"pixels\": \"frame\", \"max_ratio\": 4}]}\n",
             TERRAIN);
    const char *p = write_tmp("cut.json", script);
    snprintf(a, sizeof a, "--allow-any-path play %s --out %s/cut-out", p, cu_test_tmpdir());
    expect(a, 1, "step 'no_cut' (no_popping) at ", "between t=1.000 and t=1.100 s");
    /* the control: the shipped valley flight is smooth */
    snprintf(a, sizeof a, "play %s/assets/scripts/valley.json --out %s/valley-out", CUMULUS_SOURCE_DIR, cu_test_tmpdir());
    expect(a, 0, NULL, NULL);

    /* the pop the issue means: a cloud edited while the camera circles, with no wait for its rebake */
    snprintf(script, sizeof script,
             "{\"version\": 1, \"name\": \"cloudpop\", \"scene\": \"%s\", \"step\": 0.1, \"size\": [160, 90], \"fov\": 50,\n"
             " \"camera\": {\"orbit\": {\"cloud\": \"a\", \"radius\": 3000, \"height\": 600, \"from\": 0, \"to\": 30, \"t0\": 0, \"t1\": 3}},\n"
             " \"steps\": [\n"
             "  {\"t\": 0, \"do\": \"wait_bakes\", \"timeout\": 300},\n"
             "  {\"t\": 0, \"name\": \"cloud_steady\", \"assert\": \"no_popping\", \"max_ratio\": 4},\n"
             "  {\"t\": 1.5, \"do\": \"edit_cloud\", \"cloud\": \"a\", \"set\": {\"extinction\": 0.002}}]}\n",
             SINGLE);
    p = write_tmp("cloudpop.json", script);
    snprintf(a, sizeof a, "--allow-any-path play %s --out %s/cloudpop-out", p, cu_test_tmpdir());
    char *out = NULL, *err = NULL;
    int rc = run(a, &out, &err);
    CHECK_MSG(rc == 1, "cloudpop: exit %d, stderr %s", rc, err ? err : "");
    if (err && strstr(err, "clouds not available")) {
        fprintf(stderr, "NOTE: cloudpop is only checked for exit 1 + UNAVAILABLE: %s", err);
        CHECK(strstr(err, "step 'cloud_steady' (no_popping)") && strstr(err, "UNAVAILABLE"));
    } else {
        CHECK_MSG(err && strstr(err, "step 'cloud_steady' (no_popping)") && strstr(err, "measured largest"), "%s",
                  err ? err : "");
    }
    free(out);
    free(err);
}

static bool same_file(const char *a, const char *b) {
    size_t na = 0, nb = 0;
    char *x = cu_read_file(a, &na, 0, NULL), *y = cu_read_file(b, &nb, 0, NULL);
    bool same = x && y && na == nb && memcmp(x, y, na) == 0;
    free(x);
    free(y);
    return same;
}

static void same_frames(const char *script, int frames) {
    char a[2048];
    for (int t = 1; t <= 2; t++) {
        snprintf(a, sizeof a, "play %s/assets/scripts/%s --out %s/det%d-%s --frames --threads %d", CUMULUS_SOURCE_DIR, script,
                 cu_test_tmpdir(), t, script, t);
        char *err = NULL;
        int rc = run(a, NULL, &err);
        CHECK_MSG(rc == 0 || rc == 1, "%s: exit %d: %s", a, rc, err ? err : "");
        free(err);
    }
    int differ = 0;
    for (int k = 0; k < frames; k++) {
        char f1[700], f2[700];
        snprintf(f1, sizeof f1, "%s/det1-%s/frames/frame_%05d.png", cu_test_tmpdir(), script, k);
        snprintf(f2, sizeof f2, "%s/det2-%s/frames/frame_%05d.png", cu_test_tmpdir(), script, k);
        CHECK_MSG(cu_file_exists(f1) && cu_file_exists(f2), "%s: frame %d missing", script, k);
        if (!same_file(f1, f2)) differ++;
    }
    CHECK_MSG(differ == 0, "%s: %d of %d frames differ between --threads 1 and 2", script, differ, frames);
}

TEST(play_cli, same_frames_with_1_and_2_threads) {
    same_frames("valley.json", 17);
    same_frames("circle.json", 145);
}

TEST(play_cli, demo_writes_index_frames_and_contact_sheet) {
    char a[2048], p[700];
    /* small bake settings keep the test short; the page, frames and sheet are the main job's */
    snprintf(a, sizeof a, "demo --out %s/demo --views 4 --resolution 32 --voxels 20", cu_test_tmpdir());
    char *out = NULL, *err = NULL;
    int rc = run(a, &out, &err);
    CHECK_MSG(rc == 0 || rc == 1, "demo: exit %d: %s", rc, err ? err : "");
    CHECK_MSG(out && strstr(out, "cumulus: the result is in "), "%s", out ? out : "");
    CHECK_MSG(err && strstr(err, "bake   ["), "no progress bar: %s", err ? err : "");
    const char *files[] = {"index.html", "contact_sheet.png", "junit.xml", "frames/frame_00000.png", "frames/frame_00048.png",
                           "flyover_middle.png", "bake/manifest.json"};
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        snprintf(p, sizeof p, "%s/demo/%s", cu_test_tmpdir(), files[i]);
        CHECK_MSG(cu_file_exists(p), "demo did not write %s", files[i]);
    }
    snprintf(p, sizeof p, "%s/demo/index.html", cu_test_tmpdir());
    char *h = cu_read_file(p, NULL, 0, NULL);
    CHECK(h && strstr(h, "Table 1") && strstr(h, "738 s") && strstr(h, "328 s") && strstr(h, "18 s"));
    CHECK(h && strstr(h, "What was checked") && strstr(h, "no_popping"));
    if (rc == 1) CHECK_MSG(h && (strstr(h, "FAILED") || strstr(h, "unavailable")), "exit 1 but the page shows no failure");
    free(h);
    cu_image sheet;
    cu_error e = {0};
    snprintf(p, sizeof p, "%s/demo/contact_sheet.png", cu_test_tmpdir());
    CHECK_EQ_INT(cu_image_read_png(&sheet, p, &e), 0);
    CHECK(sheet.width >= 160 * 7 && sheet.height >= 90 * 5);
    cu_image_free(&sheet);
    free(out);
    free(err);
}
