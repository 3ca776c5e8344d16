/* test_plan_cli.c — the commands follow the bake plan by default (docs/plan.md: the run time and the
 * bake follow the plan and nothing else), through the built executable ($CUMULUS_BIN):
 *   - `cumulus render assets/scenes/plan_far.json --mode billboard` bakes only the visible cloud
 *     (bake-queued events of --log-json, per cloud), `--no-plan` bakes both, and the two 160×90
 *     frames agree within 1/255 per channel;
 *   - `cumulus bake assets/scenes/shadows_off.json` makes no transmittance map (manifest
 *     "transmittance": null) and `--no-plan` makes one per cloud;
 *   - a `cumulus bake` folder of plan_far loads in full in `render` ($CUMULUS_BAKE_DIR): no bake
 *     queued; of a pruned folder (shadows off: no maps) a run with --no-plan takes nothing and
 *     bakes every product;
 *   - the default scene's plan keeps everything: its bake has the same manifest hashes with and
 *     without the plan (small overrides here; docs/plan.md has the full-size run);
 *   - `cumulus play` plans for the script's camera path: a path that never looks up at the cloud
 *     queues no under view (slot n), --no-plan queues it;
 *   - flag errors: --plan with --no-plan, --script with --no-plan (exit 2 naming the flag);
 *   - the cloud source itself (cu_clouds_source_make, in-process): it follows the plan of its
 *     scene (no entity for the far cloud; .no_plan: both), and after an edit
 *     (cu_clouds_source_reload, or the scene watcher of `cumulus view`) it follows the edited
 *     scene's plan — in place while the plan keeps what it kept, with a new module when the
 *     plan changed (the far cloud moved into view).
 * Needs a GL (EGL headless) build.
 */
#include <cjson/cJSON.h>
#include <stb_image.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include <unistd.h>

#include "frame/gfx_scene.h"
#include "billboard_gl/cloud_source.h"
#include "core/util.h"
#include "tests/test.h"

#define PLAN_FAR CUMULUS_SOURCE_DIR "/assets/scenes/plan_far.json"
#define SHADOWS_OFF CUMULUS_SOURCE_DIR "/assets/scenes/shadows_off.json"

/* bake-queued events of --log-json (stderr) per cloud name; -1 when the log cannot be read. */
typedef struct queued { int near, far_away, other, bad, hits, near_full; } queued;

static queued count_queued(const char *err_text) {
    queued q = {0};
    if (!err_text) return (queued){-1, -1, -1, -1, -1, -1};
    const char *p = err_text;
    while (*p) {
        const char *e = strchr(p, '\n');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        if (n > 0 && p[0] == '{') {
            char *line = malloc(n + 1);
            if (line) {
                memcpy(line, p, n);
                line[n] = 0;
                cJSON *o = cJSON_Parse(line);
                const cJSON *ev = cJSON_GetObjectItemCaseSensitive(o, "event");
                const cJSON *cl = cJSON_GetObjectItemCaseSensitive(o, "cloud");
                if (!cJSON_IsObject(o)) q.bad++;
                else if (cJSON_IsString(ev) && !strcmp(ev->valuestring, "cache-hit")) q.hits++;
                else if (cJSON_IsString(ev) && !strcmp(ev->valuestring, "texture-swapped")) {
                    const cJSON *st = cJSON_GetObjectItemCaseSensitive(o, "state");
                    q.near_full += cJSON_IsString(cl) && !strcmp(cl->valuestring, "near") && cJSON_IsString(st) &&
                                   !strcmp(st->valuestring, "full");
                }
                else if (cJSON_IsString(ev) && !strcmp(ev->valuestring, "bake-queued")) {
                    const char *c = cJSON_IsString(cl) ? cl->valuestring : "";
                    if (!strcmp(c, "near")) q.near++;
                    else if (!strcmp(c, "far_away")) q.far_away++;
                    else q.other++;
                }
                cJSON_Delete(o);
                free(line);
            }
        }
        p += n;
        if (*p == '\n') p++;
    }
    return q;
}

/* `cumulus ARGS` with the cloud source's variables cleared and then `env` set (e.g.
 * "CUMULUS_BAKE_DIR='x'", or ""): the exit status, *out / *err (may be NULL) the malloc'd stdout
 * and stderr. */
static int run(const char *env, const char *args, char **out, char **err) {
    static int seq;
    char cmd[12000], fo[2048], fe[2048];
    seq++;
    snprintf(fo, sizeof fo, "%s/plan_cli%d_stdout.txt", cu_test_tmpdir(), seq);
    snprintf(fe, sizeof fe, "%s/plan_cli%d_stderr.txt", cu_test_tmpdir(), seq);
    snprintf(cmd, sizeof cmd,
             "env -u CUMULUS_BAKE_DIR -u CUMULUS_CLOUD_CACHE -u CUMULUS_CLOUDS_ASYNC -u CUMULUS_GPU_BUDGET_MB %s '%s' %s "
             ">'%s' 2>'%s'", env, cu_test_cumulus_bin(), args, fo, fe);
    int st = system(cmd);
    if (out) *out = cu_read_file(fo, NULL, 0, NULL);
    if (err) *err = cu_read_file(fe, NULL, 0, NULL);
    if (st == -1 || !WIFEXITED(st)) return -1;
    if (WEXITSTATUS(st) != 0) fprintf(stderr, "%s -> %d\n", cmd, WEXITSTATUS(st));
    return WEXITSTATUS(st);
}

/* `cumulus render plan_far` at 160×90 from the scene camera into tmp/NAME.png (env as run's):
 * the exit status, and the queued counts of its log. */
static int render_far(const char *env, const char *flags, const char *name, queued *q) {
    char args[4096], *err = NULL;
    snprintf(args, sizeof args, "render '%s' --mode billboard --size 160x90 %s --out '%s/%s.png' --log-json", PLAN_FAR,
             flags, cu_test_tmpdir(), name);
    int rc = run(env, args, NULL, &err);
    *q = count_queued(err);
    free(err);
    return rc;
}

static unsigned char *load_png(const char *name, int *w, int *h) {
    char path[2048];
    snprintf(path, sizeof path, "%s/%s.png", cu_test_tmpdir(), name);
    int n = 0;
    unsigned char *px = stbi_load(path, w, h, &n, 4);
    CHECK_MSG(px != NULL, "%s: cannot read", path);
    return px;
}

TEST(plan_cli, render_bakes_only_the_visible_cloud_and_no_plan_bakes_both_with_equal_frames) {
    queued a, b;
    CHECK_EQ_INT(render_far("", "", "far_plan", &a), 0);
    CHECK_EQ_INT(render_far("", "--no-plan", "far_all", &b), 0);
    CHECK_EQ_INT(a.bad, 0);
    CHECK_EQ_INT(b.bad, 0);
    /* one prepare job, 32 ring views, the under view and the transmittance map of the near cloud */
    CHECK_EQ_INT(a.near, 35);
    CHECK_EQ_INT(a.far_away, 0);   /* 250 km away: beyond the far plane from every allowed eye */
    CHECK_EQ_INT(b.near, 35);
    CHECK_EQ_INT(b.far_away, 35);  /* --no-plan: every product of every cloud */
    CHECK_EQ_INT(a.other + b.other, 0);
    /* the swap of the last planned view completes the set (a full set is its planned products) */
    CHECK_EQ_INT(a.near_full, 1);
    CHECK_EQ_INT(b.near_full, 1);
    int w1 = 0, h1 = 0, w2 = 0, h2 = 0;
    unsigned char *p1 = load_png("far_plan", &w1, &h1), *p2 = load_png("far_all", &w2, &h2);
    if (p1 && p2) {
        CHECK_EQ_INT(w1, 160);
        CHECK_EQ_INT(h1, 90);
        CHECK(w1 == w2 && h1 == h2);
        int worst = 0, varied = 0;
        for (int i = 0; w1 == w2 && h1 == h2 && i < w1 * h1 * 4; i++) {
            int d = abs((int)p1[i] - (int)p2[i]);
            worst = d > worst ? d : worst;
        }
        for (int i = 1; i < w1 * h1; i++) varied += memcmp(p1 + 4 * i, p1, 4) != 0; /* not one flat colour */
        CHECK_MSG(worst <= 1, "pruned and unpruned frames differ by %d/255", worst);
        CHECK(varied > 0);
    }
    stbi_image_free(p1);
    stbi_image_free(p2);
}

/* The manifest's clouds; NULL when it cannot be read. */
static cJSON *manifest(const char *dir) {
    char path[2048];
    int n = snprintf(path, sizeof path, "%s/manifest.json", dir);
    CHECK_MSG(n >= 0 && (size_t)n < sizeof path, "%s: path too long", dir);
    if (n < 0 || (size_t)n >= sizeof path) return NULL;
    char *text = cu_read_file(path, NULL, 0, NULL);
    CHECK_MSG(text != NULL, "%s: cannot read", path);
    if (!text) return NULL;
    cJSON *root = cJSON_Parse(text);
    free(text);
    CHECK_MSG(root != NULL, "%s: not JSON", path);
    return root;
}

static int count_null(const cJSON *root, const char *key, int *clouds) {
    int nulls = 0;
    *clouds = 0;
    const cJSON *c;
    cJSON_ArrayForEach(c, cJSON_GetObjectItemCaseSensitive(root, "clouds")) {
        (*clouds)++;
        const cJSON *v = cJSON_GetObjectItemCaseSensitive(c, key);
        nulls += v == NULL || cJSON_IsNull(v);
    }
    return nulls;
}

TEST(plan_cli, bake_follows_the_plan_by_default_and_no_plan_bakes_everything) {
    char cmd[4096], dir_p[2048], dir_n[2048], dir_x[2048];
    const char *tmp = cu_test_tmpdir();
    snprintf(dir_p, sizeof dir_p, "%s/so_plan", tmp);
    snprintf(dir_n, sizeof dir_n, "%s/so_all", tmp);
    snprintf(dir_x, sizeof dir_x, "%s/so_explicit", tmp);
    const char *small = "--views 4 --resolution 32 --voxels 24 --orders 2";
    snprintf(cmd, sizeof cmd, "bake '%s' --out '%s' %s", SHADOWS_OFF, dir_p, small);
    CHECK_EQ_INT(run("", cmd, NULL, NULL), 0);
    snprintf(cmd, sizeof cmd, "bake '%s' --out '%s' %s --no-plan", SHADOWS_OFF, dir_n, small);
    CHECK_EQ_INT(run("", cmd, NULL, NULL), 0);
    snprintf(cmd, sizeof cmd, "bake '%s' --out '%s' %s --plan", SHADOWS_OFF, dir_x, small); /* still accepted */
    CHECK_EQ_INT(run("", cmd, NULL, NULL), 0);
    cJSON *mp = manifest(dir_p), *mn = manifest(dir_n), *mx = manifest(dir_x);
    int cp = 0, cn = 0, cx = 0;
    if (mp && mn && mx) {
        int np = count_null(mp, "transmittance", &cp), nn = count_null(mn, "transmittance", &cn),
            nx = count_null(mx, "transmittance", &cx);
        CHECK_EQ_INT(np, cp); /* shadows off: no map is needed */
        CHECK_EQ_INT(nn, 0);  /* --no-plan: one per cloud */
        CHECK_EQ_INT(nx, cx); /* --plan: the default */
        CHECK_EQ_INT(cp, 3);
        CHECK_EQ_INT(cn, 3);
        CHECK_EQ_INT(cx, 3);
    }
    cJSON_Delete(mp);
    cJSON_Delete(mn);
    cJSON_Delete(mx);
}

TEST(plan_cli, a_planned_bake_folder_loads_in_render_with_nothing_to_bake) {
    char args[4096], dir[2048], env[2300], *out = NULL;
    snprintf(dir, sizeof dir, "%s/far_bake", cu_test_tmpdir());
    snprintf(args, sizeof args, "bake '%s' --out '%s' --json", PLAN_FAR, dir);
    CHECK_EQ_INT(run("", args, &out, NULL), 0);
    cJSON *rep = out ? cJSON_Parse(out) : NULL;
    const cJSON *images = cJSON_GetObjectItemCaseSensitive(rep, "images");
    /* the near cloud only: 32 ring views, the under view, the transmittance map (everything: 68) */
    CHECK_MSG(cJSON_IsNumber(images) && images->valueint == 34, "bake report: %s", out ? out : "(none)");
    cJSON_Delete(rep);
    free(out);
    snprintf(env, sizeof env, "CUMULUS_BAKE_DIR='%s'", dir);
    queued a, b, c;
    CHECK_EQ_INT(render_far(env, "", "far_loaded", &a), 0);
    CHECK_EQ_INT(a.bad, 0);
    CHECK_EQ_INT(a.near + a.far_away + a.other, 0); /* every planned set came from the folder */
    CHECK_EQ_INT(a.hits, 1);                        /* the near cloud's set */
    /* (with --no-plan the same folder serves both clouds: the near set is complete, and the far
     * cloud's full set has the same content hash — x/z do not change the images) */

    /* A pruned folder is never taken for a full one: plan_far with shadows off (no map is
     * planned) and a small bake, baked following the plan, then drawn with and without it. */
    char scene[1024], args2[4200], dir2[1024], env2[1100];
    snprintf(scene, sizeof scene, "%s/far_off.json", cu_test_tmpdir());
    char *text = cu_read_file(PLAN_FAR, NULL, 0, NULL);
    cJSON *root = text ? cJSON_Parse(text) : NULL;
    free(text);
    CHECK(root != NULL);
    if (!root) return;
    cJSON *bake = cJSON_GetObjectItemCaseSensitive(root, "bake");
    cJSON_ReplaceItemInObjectCaseSensitive(bake, "views", cJSON_CreateNumber(8));
    cJSON_ReplaceItemInObjectCaseSensitive(bake, "resolution", cJSON_CreateNumber(64));
    cJSON_ReplaceItemInObjectCaseSensitive(bake, "voxels", cJSON_CreateNumber(24));
    cJSON_ReplaceItemInObjectCaseSensitive(root, "shadows", cJSON_CreateString("off"));
    char *js = cJSON_Print(root);
    cJSON_Delete(root);
    FILE *f = js ? fopen(scene, "wb") : NULL;
    CHECK(f != NULL);
    if (f) {
        fputs(js, f);
        fclose(f);
    }
    free(js);
    if (!f) return;
    snprintf(dir2, sizeof dir2, "%s/far_off_bake", cu_test_tmpdir());
    snprintf(args2, sizeof args2, "bake '%s' --out '%s'", scene, dir2);
    CHECK_EQ_INT(run("", args2, NULL, NULL), 0);
    snprintf(env2, sizeof env2, "CUMULUS_BAKE_DIR='%s'", dir2);
    char *err = NULL;
    snprintf(args2, sizeof args2, "render '%s' --mode billboard --size 160x90 --out '%s/far_off.png' --log-json", scene,
             cu_test_tmpdir());
    CHECK_EQ_INT(run(env2, args2, NULL, &err), 0);
    b = count_queued(err);
    free(err);
    CHECK_EQ_INT(b.near + b.far_away + b.other, 0);
    CHECK_EQ_INT(b.hits, 1);
    snprintf(args2, sizeof args2, "render '%s' --mode billboard --size 160x90 --no-plan --out '%s/far_off_all.png' --log-json",
             scene, cu_test_tmpdir());
    err = NULL;
    CHECK_EQ_INT(run(env2, args2, NULL, &err), 0);
    c = count_queued(err);
    free(err);
    CHECK_EQ_INT(c.hits, 0);
    CHECK_EQ_INT(c.near, 11);     /* prepare, 8 ring views, under view, transmittance map */
    CHECK_EQ_INT(c.far_away, 11);
}

TEST(plan_cli, default_scene_bake_is_the_same_with_and_without_the_plan) {
    char cmd[4096], dir_p[2048], dir_n[2048];
    snprintf(dir_p, sizeof dir_p, "%s/def_plan", cu_test_tmpdir());
    snprintf(dir_n, sizeof dir_n, "%s/def_all", cu_test_tmpdir());
    const char *small = "--views 4 --resolution 32 --voxels 24 --orders 2";
    snprintf(cmd, sizeof cmd, "bake default --out '%s' %s", dir_p, small);
    CHECK_EQ_INT(run("", cmd, NULL, NULL), 0);
    snprintf(cmd, sizeof cmd, "bake default --out '%s' %s --no-plan", dir_n, small);
    CHECK_EQ_INT(run("", cmd, NULL, NULL), 0);
    cJSON *mp = manifest(dir_p), *mn = manifest(dir_n);
    if (mp && mn) {
        const cJSON *a = cJSON_GetObjectItemCaseSensitive(mp, "clouds"), *b = cJSON_GetObjectItemCaseSensitive(mn, "clouds");
        CHECK_EQ_INT(cJSON_GetArraySize(a), 7);
        CHECK_EQ_INT(cJSON_GetArraySize(b), 7);
        for (int i = 0; i < cJSON_GetArraySize(a) && i < cJSON_GetArraySize(b); i++) {
            const cJSON *ha = cJSON_GetObjectItemCaseSensitive(cJSON_GetArrayItem(a, i), "hash");
            const cJSON *hb = cJSON_GetObjectItemCaseSensitive(cJSON_GetArrayItem(b, i), "hash");
            CHECK(cJSON_IsString(ha) && cJSON_IsString(hb));
            if (cJSON_IsString(ha) && cJSON_IsString(hb)) CHECK_STR(ha->valuestring, hb->valuestring);
        }
    }
    cJSON_Delete(mp);
    cJSON_Delete(mn);
}

TEST(plan_cli, plan_flags_are_checked) {
    char *err = NULL;
    char args[4096];
    snprintf(args, sizeof args, "bake default --out '%s/never' --plan --no-plan", cu_test_tmpdir());
    CHECK_EQ_INT(run("", args, NULL, &err), 2);
    CHECK_MSG(err && strstr(err, "--no-plan"), "%s", err ? err : "(no stderr)");
    free(err);
    err = NULL;
    snprintf(args, sizeof args, "bake default --out '%s/never' --no-plan --script x.json", cu_test_tmpdir());
    CHECK_EQ_INT(run("", args, NULL, &err), 2);
    CHECK_MSG(err && strstr(err, "--script"), "%s", err ? err : "(no stderr)");
    free(err);
}

/* bake-queued events in slot `slot` (-1: any, the prepare jobs included) of a --log-json stderr text. */
static int queued_slot(const char *err_text, int slot) {
    int n = 0;
    char key[64];
    snprintf(key, sizeof key, "\"slot\":%d,", slot);
    for (const char *p = err_text; p && (p = strstr(p, "\"event\":\"bake-queued\"")); p++) {
        const char *e = strchr(p, '\n');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        const char *k = slot < 0 ? p : strstr(p, key);
        n += k && (size_t)(k - p) < len;
    }
    return n;
}

TEST(plan_cli, play_plans_for_the_script_camera_path) {
    const char *tmp = cu_test_tmpdir();
    char scene[1024], script[1024], args[4096];
    snprintf(scene, sizeof scene, "%s/single_cloud.json", tmp);
    size_t n = 0;
    char *text = cu_read_file(CUMULUS_SOURCE_DIR "/assets/scenes/single_cloud.json", &n, 0, NULL);
    CHECK(text != NULL);
    if (!text) return;
    CHECK(cu_write_file_atomic(scene, text, n, NULL) == 0);
    free(text);
    /* valley.json's path (eyes 700-900 m high, looking at 500 m): never up at the 1500-m cloud */
    const char *js =
        "{\"version\": 1, \"name\": \"plan_path\", \"scene\": \"single_cloud.json\", \"step\": 0.5, \"size\": [160, 90],"
        " \"fov\": 60, \"camera\": {\"keys\": [{\"t\": 0, \"eye\": [-3000, 700, -500], \"look\": [0, 500, 0]},"
        " {\"t\": 2, \"eye\": [-1500, 800, 1500], \"look\": [0, 500, 0]}, {\"t\": 4, \"eye\": [500, 900, 2500], \"look\": [0, 500, 0]}]},"
        " \"steps\": []}";
    snprintf(script, sizeof script, "%s/plan_path.json", tmp);
    CHECK(cu_write_file_atomic(script, js, strlen(js), NULL) == 0);
    char *e1 = NULL, *e2 = NULL;
    snprintf(args, sizeof args, "play '%s' --out '%s/play_plan' --log-json", script, tmp);
    CHECK_EQ_INT(run("", args, NULL, &e1), 0);
    snprintf(args, sizeof args, "play '%s' --out '%s/play_all' --no-plan --log-json", script, tmp);
    CHECK_EQ_INT(run("", args, NULL, &e2), 0);
    /* single_cloud: 32 ring views (slots 0-31), the under view 32, the map 33, the prepare job -1 */
    CHECK_EQ_INT(queued_slot(e1, 32), 0);
    CHECK_EQ_INT(queued_slot(e2, 32), 1);
    CHECK_EQ_INT(queued_slot(e1, 33), 1);
    CHECK_EQ_INT(queued_slot(e1, -1), 34);
    CHECK_EQ_INT(queued_slot(e2, -1), 35);
    CHECK_MSG(e1 && strstr(e1, "(script camera)"), "the play's plan is not the script's");
    free(e1);
    free(e2);
}

/* ---- the cloud source, in-process ------------------------------------------------------------ */

static const char *k_far =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4364, 0.8729, 0.2182]},"
    " \"terrain\": {\"seed\": 3, \"size\": 8000, \"resolution\": 33, \"height\": 300},"
    " \"shadows\": \"physical\","
    " \"bake\": {\"views\": 4, \"resolution\": 16, \"voxels\": 12, \"orders\": 1, \"pattern_radius\": 1},"
    " \"clouds\": [{\"name\": \"near\", \"position\": [0, 1500, 0], \"extinction\": %g,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]},"
    "  {\"name\": \"far_away\", \"position\": [%g, 1500, 0], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]}%s],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"far\": 100000}}";

static const char *k_added =
    ", {\"name\": \"added\", \"position\": [1500, 1800, 500], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [300, 200, 250], \"density_center\": 1, \"density_surface\": 0.2}]}";

static bool far_text(char *buf, size_t cap, double ext, double far_x, bool added) {
    snprintf(buf, cap, k_far, ext, far_x, added ? k_added : "");
    return true;
}

static bool far_scene(cu_scene *s, double ext, double far_x, bool added) {
    char text[4096];
    far_text(text, sizeof text, ext, far_x, added);
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(s, text, strlen(text), "far", &err);
    CHECK_MSG(st == 0, "scene: %s", err.msg);
    return st == 0;
}

static int entities(void *src) {
    cu_clouds *m = cu_clouds_source_module(src);
    if (!m) return -1;
    int n = 0;
    cu_iter it = cu_query_iter(cu_clouds_source_world(src), &(cu_query_desc){.with = {cu_clouds_query_components(m).cloud}});
    while (cu_iter_next(&it)) n += it.count;
    return n;
}

static unsigned products(void *src, int i) {
    const cu_plan *p = cu_clouds_source_plan(src);
    return p && i < p->cloud_count ? p->clouds[i].products : 0xffu;
}

TEST(plan_cli, source_follows_the_plan_and_replans_after_edits) {
    cu_scene s1, s2, s3, s4;
    if (!far_scene(&s1, 0.01, 250000, false)) return;
    far_scene(&s2, 0.012, 250000, false);       /* an edit the plan does not see */
    far_scene(&s3, 0.012, 250000, true);        /* + a visible cloud: kept in full */
    far_scene(&s4, 0.012, 3000, true);          /* the far cloud moves into view: the plan changes */
    cu_gfx_session sess;
    cu_error err = {0};
    if (cu_gfx_session_begin_headless(&sess, NULL, &err)) {
        CHECK_MSG(0, "headless session: %s", err.msg);
        goto done;
    }
    void *src = NULL, *all = NULL;
    CHECK_EQ_INT(cu_clouds_source_make(&s1, &(cu_clouds_source_desc){.threads = 2}, &src, &err), 0);
    CHECK_EQ_INT(cu_clouds_source_make(&s1, &(cu_clouds_source_desc){.threads = 2, .no_plan = true}, &all, &err), 0);
    if (!src || !all) goto end;
    CHECK(cu_clouds_source_plan(all) == NULL);
    CHECK_EQ_INT(entities(all), 2);
    CHECK(cu_clouds_source_plan(src) != NULL);
    CHECK_EQ_INT((int)products(src, 0), CU_PLAN_ALL);
    CHECK_EQ_INT((int)products(src, 1), 0);
    CHECK_EQ_INT(entities(src), 1);
    CHECK_EQ_INT(cu_clouds_incomplete(cu_clouds_source_module(src)), 0);
    /* (a module made again starts with zero stats: edits and clouds_added tell the two paths
     * apart — a module pointer may be reused by the allocator) */
    /* the same plan: reloaded in place, only the edited cloud bakes */
    int changed = -1;
    CHECK_EQ_INT(cu_clouds_source_reload(src, &s2, &changed, &err), 0);
    CHECK_EQ_INT(changed, 1);
    CHECK(cu_clouds_query_stats(cu_clouds_source_module(src)).edits >= 1); /* the same module, its set rebaked */
    CHECK_EQ_INT((int)products(src, 1), 0);
    CHECK_EQ_INT(entities(src), 1);
    /* an added cloud the new plan keeps in full: in place too, the plan is the new scene's */
    CHECK_EQ_INT(cu_clouds_source_reload(src, &s3, &changed, &err), 0);
    CHECK_EQ_INT(changed, 1);
    CHECK_EQ_INT((int)cu_clouds_query_stats(cu_clouds_source_module(src)).clouds_added, 1);
    const cu_plan *p3 = cu_clouds_source_plan(src);
    CHECK(p3 && p3->cloud_count == 3);
    CHECK_EQ_INT((int)products(src, 2), CU_PLAN_ALL);
    CHECK(cu_clouds_bake_all(cu_clouds_source_module(src), cu_clouds_source_world(src), 60));
    CHECK_EQ_INT(entities(src), 2);
    /* the far cloud comes into view: the plan changed, so the module is made again from s4 */
    CHECK_EQ_INT(cu_clouds_source_reload(src, &s4, &changed, &err), 0);
    CHECK_EQ_INT(changed, 3);
    CHECK_EQ_INT((int)cu_clouds_query_stats(cu_clouds_source_module(src)).clouds_added, 0); /* a new module */
    CHECK_EQ_INT((int)cu_clouds_query_stats(cu_clouds_source_module(src)).edits, 0);
    CHECK_EQ_INT((int)products(src, 1), CU_PLAN_ALL);
    CHECK_EQ_INT(entities(src), 3);
    CHECK_EQ_INT(cu_clouds_incomplete(cu_clouds_source_module(src)), 0); /* synchronous: baked in the reload */
end:
    if (src) cu_clouds_gfx_source.destroy(src);
    if (all) cu_clouds_gfx_source.destroy(all);
    cu_gfx_session_end(&sess);
done:
    cu_scene_free(&s1);
    cu_scene_free(&s2);
    cu_scene_free(&s3);
    cu_scene_free(&s4);
}

/* The scene watcher (`cumulus view SCENE`): the module reloads the edited file itself; the source
 * sees the reload at the next frame and follows the edited scene's plan. */
TEST(plan_cli, source_replans_after_the_watched_scene_changes) {
    char path[1024], text[4096];
    snprintf(path, sizeof path, "%s/watched_far.json", cu_test_tmpdir());
    far_text(text, sizeof text, 0.01, 250000, false);
    CHECK(cu_write_file_atomic(path, text, strlen(text), NULL) == 0);
    cu_scene s1;
    if (!far_scene(&s1, 0.01, 250000, false)) return;
    cu_gfx_session sess;
    cu_error err = {0};
    if (cu_gfx_session_begin_headless(&sess, NULL, &err)) {
        CHECK_MSG(0, "headless session: %s", err.msg);
        cu_scene_free(&s1);
        return;
    }
    void *src = NULL;
    CHECK_EQ_INT(cu_clouds_source_make(&s1, &(cu_clouds_source_desc){.threads = 2, .watch_scene = path}, &src, &err), 0);
    if (!src) goto end;
    CHECK_EQ_INT(entities(src), 1);
    usleep(50 * 1000);
    far_text(text, sizeof text, 0.01, 3000.5, false); /* the far cloud comes into view */
    CHECK(cu_write_file_atomic(path, text, strlen(text), NULL) == 0);
    cu_view_desc v = {.fov = 60, .near_plane = 1, .far_plane = 100000, .eye = {-3000, 50, 0}, .look = {0, 1500, 0}};
    const cu_cloud_quad *q = NULL;
    double t0 = cu_wall_seconds();
    while (products(src, 1) != CU_PLAN_ALL && cu_wall_seconds() - t0 < 20) {
        cu_clouds_gfx_source.frame(src, &v, &q);
        usleep(20 * 1000);
    }
    CHECK_MSG(products(src, 1) == CU_PLAN_ALL, "the edited scene was not planned again");
    /* made again: the watcher's own reload counted in the old module, not in this one */
    CHECK_EQ_INT((int)cu_clouds_query_stats(cu_clouds_source_module(src)).reloads, 0);
    CHECK_EQ_INT(cu_clouds_incomplete(cu_clouds_source_module(src)), 0);
    CHECK_EQ_INT(entities(src), 2);
    cu_clouds_gfx_source.destroy(src);
end:
    cu_gfx_session_end(&sess);
    cu_scene_free(&s1);
}
