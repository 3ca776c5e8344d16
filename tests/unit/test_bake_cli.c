/* test_bake_cli.c — `cumulus bake` and `cumulus render --mode volume` as a user calls them
 * (docs/contract.md §6): exit codes for bad flags and files, the --json shape, the cache through the CLI,
 * thread independence of the written files, the volume frame and its --float dumps.
 * The binary comes from the CUMULUS_BIN environment variable (set by module.cmake). */
#include <cjson/cJSON.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "core/image.h"
#include "core/util.h"
#include "tests/test.h"


static int run(const char *args, char **out, char **err) { return cu_test_run_cumulus(args, out, err); }

static const char *SCENE =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},\n"
    " \"bake\": {\"views\": 3, \"resolution\": 20, \"voxels\": 18, \"orders\": 2, \"pattern_radius\": 2},\n"
    " \"clouds\": [{\"name\": \"c\", \"position\": [200, 1500, -100], \"yaw\": 30, \"extinction\": 0.01,\n"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, "
    "\"density_surface\": 0.2}]}],\n"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60}}\n";

static const char *scene_file(void) {
    static char p[512];
    if (!p[0]) {
        snprintf(p, sizeof p, "%s/scene.json", cu_test_tmpdir());
        cu_write_file_atomic(p, SCENE, strlen(SCENE), NULL);
    }
    return p;
}

static void expect_exit(const char *args, int code, const char *needle) {
    char *err = NULL;
    int rc = run(args, NULL, &err);
    CHECK_MSG(rc == code, "cumulus %s: exit %d, expected %d (stderr: %s)", args, rc, code, err ? err : "");
    if (needle) CHECK_MSG(err && strstr(err, needle), "cumulus %s: stderr lacks '%s': %s", args, needle, err ? err : "");
    free(err);
}

TEST(bake_cli, bad_flags_exit_2_naming_the_flag) {
    char a[2048];
    const char *s = scene_file(), *t = cu_test_tmpdir();
    snprintf(a, sizeof a, "bake %s --out %s/o --views 0", s, t);
    expect_exit(a, 2, "--views");
    snprintf(a, sizeof a, "bake %s --out %s/o --resolution abc", s, t);
    expect_exit(a, 2, "--resolution");
    snprintf(a, sizeof a, "bake %s --out %s/o --voxels 100000", s, t);
    expect_exit(a, 2, "--voxels");
    snprintf(a, sizeof a, "bake %s --out %s/o --orders", s, t);
    expect_exit(a, 2, "--orders");
    snprintf(a, sizeof a, "bake %s --out %s/o --threads -1", s, t);
    expect_exit(a, 2, "--threads");
    snprintf(a, sizeof a, "bake %s --out %s/o --frobnicate", s, t);
    expect_exit(a, 2, "--frobnicate");
    snprintf(a, sizeof a, "bake %s", s);
    expect_exit(a, 2, "--out");
    expect_exit("bake --out x", 2, "SCENE");
    snprintf(a, sizeof a, "bake %s/no-such-scene.json --out %s/o", t, t);
    expect_exit(a, 2, "no-such-scene.json");
    /* a scene with a syntax error: file:line:col */
    char p[600];
    snprintf(p, sizeof p, "%s/broken.json", t);
    const char *broken = "{\n  \"version\": 1,\n  \"clouds\": [}\n";
    cu_write_file_atomic(p, broken, strlen(broken), NULL);
    snprintf(a, sizeof a, "bake %s --out %s/o", p, t);
    expect_exit(a, 2, "broken.json:3:");
    snprintf(a, sizeof a, "render %s --mode volume --size 0x5 --out %s/f.png", s, t);
    expect_exit(a, 2, "--size");
}

TEST(bake_cli, json_shape_cache_and_threads) {
    char a[2048], *out = NULL;
    const char *s = scene_file(), *t = cu_test_tmpdir();
    for (int pass = 0; pass < 2; pass++) {
        /* --no-plan: every product (the scene has no terrain, so the plan would leave out the map) */
        snprintf(a, sizeof a, "bake %s --out %s/j%d --cache %s/cache --threads %d --json --float --no-plan", s, t, pass, t,
                 pass + 1);
        CHECK_EQ_INT(run(a, &out, NULL), 0);
        cJSON *j = out ? cJSON_Parse(out) : NULL;
        CHECK_MSG(j != NULL, "not JSON: %s", out ? out : "(none)");
        const cJSON *st = cJSON_GetObjectItemCaseSensitive(j, "stages");
        const char *keys[] = {"generator", "pattern", "absorption", "scattering", "raycast", "total"};
        for (int k = 0; k < 6; k++) CHECK_MSG(cJSON_IsNumber(cJSON_GetObjectItemCaseSensitive(st, keys[k])), "%s", keys[k]);
        CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(j, "images")->valuedouble, 5);
        CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(j, "threads")->valuedouble, pass + 1);
        const cJSON *c = cJSON_GetObjectItemCaseSensitive(j, "cache");
        CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(c, "hits")->valuedouble, pass);
        CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(c, "misses")->valuedouble, 1 - pass);
        cJSON_Delete(j);
        free(out);
        out = NULL;
    }
    /* a fresh bake with 2 threads (no cache) writes the same bytes as the 1-thread one */
    snprintf(a, sizeof a, "bake %s --out %s/j2 --threads 2 --float --no-plan", s, t);
    CHECK_EQ_INT(run(a, &out, NULL), 0);
    CHECK(out && strstr(out, "ray casting") && strstr(out, "334")); /* the Table 1 comparison */
    free(out);
    const char *files[] = {"manifest.json", "cloud_0_c/view_001.png", "cloud_0_c/under.pfm",
                           "cloud_0_c/transmittance.png", "cloud_0_c/view_002_alpha.pfm"};
    for (int k = 0; k < 5; k++) {
        char p1[1024], p2[1024], p3[1024];
        snprintf(p1, sizeof p1, "%s/j0/%s", t, files[k]);
        snprintf(p2, sizeof p2, "%s/j1/%s", t, files[k]);
        snprintf(p3, sizeof p3, "%s/j2/%s", t, files[k]);
        size_t n1 = 0, n2 = 0, n3 = 0;
        char *b1 = cu_read_file(p1, &n1, 0, NULL), *b2 = cu_read_file(p2, &n2, 0, NULL), *b3 = cu_read_file(p3, &n3, 0, NULL);
        CHECK_MSG(b1 && b2 && b3 && n1 == n2 && n1 == n3 && !memcmp(b1, b2, n1) && !memcmp(b1, b3, n1), "%s differs",
                  files[k]);
        free(b1);
        free(b2);
        free(b3);
    }
}

TEST(bake_cli, render_volume_frame_and_float) {
    char a[2048];
    const char *s = scene_file(), *t = cu_test_tmpdir();
    snprintf(a, sizeof a,
             "render %s --mode volume --eye -3000,50,0 --look 0,1500,0 --fov 30 --size 33x21 --voxels 18 --threads 2 "
             "--out %s/v.png --float %s/v",
             s, t, t);
    char *err = NULL;
    CHECK_MSG(run(a, NULL, &err) == 0, "render failed: %s", err ? err : "");
    free(err);
    char p[1024];
    snprintf(p, sizeof p, "%s/v.png", t);
    cu_image img;
    CHECK_EQ_INT(cu_image_read_png(&img, p, NULL), 0);
    CHECK_EQ_INT(img.width, 33);
    CHECK_EQ_INT(img.height, 21);
    cu_image_free(&img);
    int w, h, ch;
    float *alpha = NULL;
    snprintf(p, sizeof p, "%s/v_alpha.pfm", t);
    CHECK_EQ_INT(cu_pfm_read(p, &w, &h, &ch, &alpha, NULL), 0);
    CHECK(alpha && w == 33 && h == 21 && ch == 1);
    /* the look-at point is the cloud centre: the middle pixel is cloud, a corner is sky */
    if (alpha) {
        CHECK(alpha[10 * 33 + 16] > 0.5f);
        CHECK(alpha[0] == 0.0f);
    }
    free(alpha);
}

static double pfm_mean(const char *path, int *n_out) {
    int w = 0, h = 0, ch = 0;
    float *d = NULL;
    if (cu_pfm_read(path, &w, &h, &ch, &d, NULL)) return -1;
    double s = 0;
    for (int i = 0; i < w * h * ch; i++) s += d[i];
    free(d);
    *n_out = w * h * ch;
    return s / (w * h * ch);
}

/* Single scattering of the ray caster against the Monte Carlo reference renderer (docs/contract.md §3:
 * every error is measured against it), both limited to order 1 so the light field's multiple
 * scattering is out of the comparison: the mean radiance and alpha of the cloud must agree. */
TEST(bake_cli, single_scattering_matches_reference_renderer) {
    char a[2048];
    const char *t = cu_test_tmpdir();
    const char *view = "--eye 3000,0,0 --look 0,1500,0 --fov 15.3 --size 32x32 --threads 2";
    const char *scene = CUMULUS_SOURCE_DIR "/assets/scenes/single_cloud.json";
    snprintf(a, sizeof a, "render %s --mode volume --orders 1 %s --out %s/ss_v.png --float %s/ss_v", scene, view, t, t);
    char *err = NULL;
    CHECK_MSG(run(a, NULL, &err) == 0, "volume: %s", err ? err : "");
    free(err);
    err = NULL;
    snprintf(a, sizeof a, "render %s --mode reference --max-order 1 --spp 1024 --seed 3 %s --out %s/ss_r.png --float %s/ss_r",
             scene, view, t, t);
    int rc = run(a, NULL, &err);
    if (rc == 2 && err && strstr(err, "--mode")) {
        free(err);
        SKIP("no reference mode in this build");
    }
    CHECK_MSG(rc == 0, "reference: %s", err ? err : "");
    free(err);
    char p[1024];
    int n1 = 0, n2 = 0;
    snprintf(p, sizeof p, "%s/ss_v.pfm", t);
    double lv = pfm_mean(p, &n1);
    snprintf(p, sizeof p, "%s/ss_r.pfm", t);
    double lr = pfm_mean(p, &n2);
    snprintf(p, sizeof p, "%s/ss_v_alpha.pfm", t);
    double av = pfm_mean(p, &n1);
    snprintf(p, sizeof p, "%s/ss_r_alpha.pfm", t);
    double ar = pfm_mean(p, &n2);
    fprintf(stderr, "single scattering mean radiance: volume %.7f reference %.7f; alpha %.5f vs %.5f\n", lv, lr, av, ar);
    CHECK(lv > 0 && lr > 0);
    CHECK_MSG(fabs(lv - lr) <= 0.03 * lr, "radiance %.7f vs %.7f", lv, lr);
    CHECK_MSG(fabs(av - ar) <= 0.01 * ar, "alpha %.5f vs %.5f", av, ar);
}

/* `render --mode volume` from a baked observer (eye, centre, fov and size from the manifest)
 * reproduces the baked view: the two paths build their cameras and object-space rays
 * differently (per camera vs per ray, yaw 30°), so this checks both against each other. */
TEST(bake_cli, volume_frame_at_a_baked_observer_reproduces_the_view) {
    char a[2048];
    const char *s = scene_file(), *t = cu_test_tmpdir();
    snprintf(a, sizeof a, "bake %s --out %s/obs --float --threads 2", s, t);
    CHECK_EQ_INT(run(a, NULL, NULL), 0);
    char p[1024];
    snprintf(p, sizeof p, "%s/obs/manifest.json", t);
    char *text = cu_read_file(p, NULL, 0, NULL);
    cJSON *m = text ? cJSON_Parse(text) : NULL;
    free(text);
    const cJSON *v = cJSON_GetArrayItem(
        cJSON_GetObjectItemCaseSensitive(cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(m, "clouds"), 0), "views"), 1);
    const cJSON *eye = cJSON_GetObjectItemCaseSensitive(v, "eye");
    double fov = cJSON_GetNumberValue(cJSON_GetObjectItemCaseSensitive(v, "fov"));
    CHECK(cJSON_IsArray(eye) && fov > 0);
    if (!cJSON_IsArray(eye)) {
        cJSON_Delete(m);
        return;
    }
    snprintf(a, sizeof a,
             "render %s --mode volume --eye %.17g,%.17g,%.17g --look 200,1500,-100 --fov %.17g --size 20x20 --out %s/obs.png "
             "--float %s/obs_frame",
             s, cJSON_GetArrayItem(eye, 0)->valuedouble, cJSON_GetArrayItem(eye, 1)->valuedouble,
             cJSON_GetArrayItem(eye, 2)->valuedouble, fov, t, t);
    cJSON_Delete(m);
    char *err = NULL;
    CHECK_MSG(run(a, NULL, &err) == 0, "render: %s", err ? err : "");
    free(err);
    const char *suffix[] = {".pfm", "_alpha.pfm"};
    for (int k = 0; k < 2; k++) {
        char p1[1024], p2[1024];
        snprintf(p1, sizeof p1, "%s/obs/cloud_0_c/view_001%s", t, suffix[k]);
        snprintf(p2, sizeof p2, "%s/obs_frame%s", t, suffix[k]);
        int w1, h1, c1, w2, h2, c2;
        float *d1 = NULL, *d2 = NULL;
        CHECK_EQ_INT(cu_pfm_read(p1, &w1, &h1, &c1, &d1, NULL), 0);
        CHECK_EQ_INT(cu_pfm_read(p2, &w2, &h2, &c2, &d2, NULL), 0);
        if (d1 && d2 && w1 == w2 && h1 == h2 && c1 == c2) {
            double maxd = 0, sum = 0;
            for (int i = 0; i < w1 * h1 * c1; i++) {
                maxd = fmax(maxd, fabs((double)d1[i] - d2[i]));
                sum += d1[i];
            }
            CHECK(sum > 0);
            CHECK_MSG(maxd < 1e-3 * (k ? 1.0 : 0.1), "%s: baked view and volume frame differ by %g", suffix[k], maxd);
        } else {
            CHECK_MSG(0, "%s: missing or mismatched PFMs", suffix[k]);
        }
        free(d1);
        free(d2);
    }
}

/* `bake [--plan] [--script S]`: the products of the plan, counted in --json; the plan
 * is the default (--plan changes nothing), --no-plan bakes every product. */
static const cJSON *products_of(const cJSON *j, const char *key) {
    return cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(j, "products"), key);
}

TEST(bake_cli, plan_bakes_what_the_plan_keeps) {
    char a[4096], *out = NULL, p[1024];
    const char *t = cu_test_tmpdir(), *src = CUMULUS_SOURCE_DIR;
    const char *small = "--views 8 --resolution 32 --voxels 24 --orders 2 --threads 2 --json";
    /* terrain only: nothing at all */
    snprintf(a, sizeof a, "bake %s/assets/scenes/terrain_only.json --out %s/pt --plan %s", src, t, small);
    CHECK_EQ_INT(run(a, &out, NULL), 0);
    cJSON *j = out ? cJSON_Parse(out) : NULL;
    CHECK_MSG(j != NULL, "not JSON: %s", out ? out : "(none)");
    CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(j, "images")->valuedouble, 0);
    CHECK(cJSON_GetObjectItemCaseSensitive(j, "samples")->valuedouble == 0);
    cJSON_Delete(j);
    free(out);
    /* shadows off: no transmittance map, no file */
    snprintf(a, sizeof a, "bake %s/assets/scenes/shadows_off.json --out %s/ps --plan %s", src, t, small);
    CHECK_EQ_INT(run(a, &out, NULL), 0);
    j = out ? cJSON_Parse(out) : NULL;
    CHECK(j != NULL);
    CHECK_EQ_INT(products_of(j, "transmittance_maps")->valuedouble, 0);
    CHECK(products_of(j, "ring_views")->valuedouble > 0);
    cJSON_Delete(j);
    free(out);
    snprintf(p, sizeof p, "%s/ps/cloud_0_castle/transmittance.png", t);
    CHECK(!cu_file_exists(p));
    snprintf(p, sizeof p, "%s/ps/cloud_0_castle/view_000.png", t);
    CHECK(cu_file_exists(p));
    /* a script whose path never looks up at the cloud: no under view (and one without --script has it) */
    for (int pass = 0; pass < 2; pass++) {
        snprintf(a, sizeof a, "bake %s/assets/scenes/single_cloud.json --out %s/pv%d --plan %s%s%s", src, t, pass, small,
                 pass ? " --script " : "", pass ? src : "");
        if (pass) strncat(a, "/assets/scripts/valley.json", sizeof a - strlen(a) - 1);
        CHECK_EQ_INT(run(a, &out, NULL), 0);
        j = out ? cJSON_Parse(out) : NULL;
        CHECK_MSG(j != NULL, "%s: not JSON", a);
        CHECK_EQ_INT(products_of(j, "under_views")->valuedouble, pass ? 0 : 1);
        CHECK_EQ_INT(products_of(j, "ring_views")->valuedouble, 8);
        cJSON_Delete(j);
        free(out);
        snprintf(p, sizeof p, "%s/pv%d/manifest.json", t, pass);
        char *m = cu_read_file(p, NULL, 0, NULL);
        cJSON *mj = m ? cJSON_Parse(m) : NULL;
        const cJSON *c0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(mj, "clouds"), 0);
        const cJSON *u = cJSON_GetObjectItemCaseSensitive(c0, "under");
        CHECK_MSG(u && (pass ? cJSON_IsNull(u) : cJSON_IsObject(u)), "pass %d: under", pass);
        cJSON_Delete(mj);
        free(m);
    }
    /* the plan is the default: --script alone plans for the script (no under view), and without
     * --plan the products are the same as with it */
    snprintf(a, sizeof a, "bake %s/assets/scenes/single_cloud.json --out %s/px %s --script %s/assets/scripts/valley.json",
             src, t, small, src);
    CHECK_EQ_INT(run(a, &out, NULL), 0);
    j = out ? cJSON_Parse(out) : NULL;
    CHECK_MSG(j != NULL, "%s: not JSON", a);
    CHECK_EQ_INT(products_of(j, "under_views")->valuedouble, 0);
    cJSON_Delete(j);
    free(out);
    snprintf(a, sizeof a, "bake %s/assets/scenes/shadows_off.json --out %s/pd %s", src, t, small);
    CHECK_EQ_INT(run(a, &out, NULL), 0);
    j = out ? cJSON_Parse(out) : NULL;
    CHECK(j != NULL);
    CHECK_EQ_INT(products_of(j, "transmittance_maps")->valuedouble, 0);
    cJSON_Delete(j);
    free(out);
    /* --no-plan: every product of every cloud (3 clouds of shadows_off: 3 maps) */
    snprintf(a, sizeof a, "bake %s/assets/scenes/shadows_off.json --out %s/pn %s --no-plan", src, t, small);
    CHECK_EQ_INT(run(a, &out, NULL), 0);
    j = out ? cJSON_Parse(out) : NULL;
    CHECK(j != NULL);
    CHECK_EQ_INT(products_of(j, "transmittance_maps")->valuedouble, 3);
    CHECK_EQ_INT(products_of(j, "under_views")->valuedouble, 3);
    cJSON_Delete(j);
    free(out);
    snprintf(p, sizeof p, "%s/pn/cloud_0_castle/transmittance.png", t);
    CHECK(cu_file_exists(p));
    /* --script feeds the plan: not with --no-plan; --plan and --no-plan contradict */
    snprintf(a, sizeof a, "bake %s/assets/scenes/single_cloud.json --out %s/px2 --no-plan --script %s/assets/scripts/valley.json",
             src, t, src);
    expect_exit(a, 2, "--script");
    snprintf(a, sizeof a, "bake %s/assets/scenes/single_cloud.json --out %s/px3 --plan --no-plan", src, t);
    expect_exit(a, 2, "--no-plan");
}
