/* test_plan_cli.c — the commands follow the bake plan by default (issue 11: "the runtime and the
 * bake follow this plan and nothing else"), through the built executable ($CUMULUS_BIN):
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
 *   - flag errors: --plan with --no-plan, --script with --no-plan (exit 2 naming the flag).
 * Needs a GL (EGL headless) build for the render cases.
 */
#include <cjson/cJSON.h>
#include <stb_image.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "core/util.h"
#include "tests/test.h"

#define PLAN_FAR CUMULUS_SOURCE_DIR "/assets/scenes/plan_far.json"
#define SHADOWS_OFF CUMULUS_SOURCE_DIR "/assets/scenes/shadows_off.json"

/* bake-queued events of --log-json (stderr) per cloud name; -1 when the log cannot be read. */
typedef struct queued { int near, far_away, other, bad, hits; } queued;

static queued count_queued(const char *err_text) {
    queued q = {0};
    if (!err_text) return (queued){-1, -1, -1, -1, -1};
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
    snprintf(path, sizeof path, "%s/manifest.json", dir);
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
