/* test_runtime_cli.c — `--log-json` of the cloud run-time through the executable (docs/runtime_systems.md):
 * `cumulus render SCENE ... --mode billboard --log-json` prints one JSON object per stderr line;
 * the bake of the run-time shows as bake-queued → bake-done → texture-swapped per view, and a run
 * on a matching `cumulus bake` folder ($CUMULUS_BAKE_DIR) shows cache-hit and queues no bake;
 * $CUMULUS_GPU_BUDGET_MB bounds the layers' GPU memory (evictions show as texture-evicted) and a
 * bad value is an input error (exit 2) naming the variable.
 * --no-plan throughout: the counts are those of every product (the scene has no terrain, so its
 * plan leaves out the transmittance map; tests/unit/test_plan_cli.c checks the plan's counts).
 * Needs $CUMULUS_BIN and a GL (EGL headless) build.
 */
#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "core/util.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]}, \"shadows\": \"off\","
    " \"bake\": {\"views\": 8, \"resolution\": 32, \"voxels\": 16, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"solo\", \"position\": [0, 1500, 0], \"extinction\": 0.02,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

typedef struct counts { int lines, bad, queued, done, swapped, hit, miss, full_swaps, evicted; } counts;

static counts read_events(const char *path) {
    counts c = {0};
    FILE *f = fopen(path, "rb");
    CHECK_MSG(f != NULL, "%s", path);
    if (!f) return c;
    char line[8192];
    while (fgets(line, sizeof line, f)) {
        if (line[0] != '{') continue; /* not ours (e.g. a driver's message) */
        c.lines++;
        cJSON *o = cJSON_Parse(line);
        if (!cJSON_IsObject(o)) {
            c.bad++;
            cJSON_Delete(o);
            continue;
        }
        const cJSON *ev = cJSON_GetObjectItemCaseSensitive(o, "event");
        const cJSON *cl = cJSON_GetObjectItemCaseSensitive(o, "cloud");
        if (cJSON_IsString(ev) && cJSON_IsString(cl) && !strcmp(cl->valuestring, "solo")) {
            const char *e = ev->valuestring;
            c.queued += !strcmp(e, "bake-queued");
            c.done += !strcmp(e, "bake-done");
            c.hit += !strcmp(e, "cache-hit");
            c.miss += !strcmp(e, "cache-miss");
            c.evicted += !strcmp(e, "texture-evicted");
            if (!strcmp(e, "texture-swapped")) {
                c.swapped++;
                const cJSON *st = cJSON_GetObjectItemCaseSensitive(o, "state");
                c.full_swaps += cJSON_IsString(st) && !strcmp(st->valuestring, "full");
            }
        }
        cJSON_Delete(o);
    }
    fclose(f);
    return c;
}

TEST(runtime_cli, render_log_json_follows_the_bake) {
    const char *bin = getenv("CUMULUS_BIN");
    CHECK_MSG(bin && *bin, "CUMULUS_BIN is not set");
    if (!bin || !*bin) return;
    const char *tmp = cu_test_tmpdir();
    char scene[1024], cmd[8192], ev1[1024], ev2[1024], ev3[1024], bake[1024];
    snprintf(scene, sizeof scene, "%s/cli_scene.json", tmp);
    FILE *f = fopen(scene, "wb");
    CHECK(f != NULL);
    if (!f) return;
    fputs(k_scene, f);
    fclose(f);
    snprintf(ev1, sizeof ev1, "%s/ev_render.jsonl", tmp);
    snprintf(cmd, sizeof cmd,
             "env -u CUMULUS_BAKE_DIR -u CUMULUS_CLOUD_CACHE -u CUMULUS_CLOUDS_ASYNC -u CUMULUS_GPU_BUDGET_MB '%s' render '%s' --eye -3000,50,0 "
             "--look 0,1500,0 --size 64x36 --mode billboard --no-plan --out '%s/cli.png' --log-json 2> '%s'",
             bin, scene, tmp, ev1);
    int rc = system(cmd);
    CHECK_MSG(rc == 0, "%s -> %d", cmd, rc);
    counts c = read_events(ev1);
    CHECK(c.lines > 0);
    CHECK_EQ_INT(c.bad, 0);
    /* one prepare job and 10 views (8 ring, under, transmittance) */
    CHECK_EQ_INT(c.queued, 11);
    CHECK_EQ_INT(c.done, 11);
    CHECK_EQ_INT(c.swapped, 10);
    CHECK_EQ_INT(c.full_swaps, 1); /* the last swap completes the set */
    CHECK_EQ_INT(c.evicted, 0);    /* no budget: nothing is evicted */

    /* the same scene baked to a folder: the run-time takes it from there (cache hit, no bake) */
    snprintf(bake, sizeof bake, "%s/cli_bake", tmp);
    snprintf(ev2, sizeof ev2, "%s/ev_bake.jsonl", tmp);
    snprintf(cmd, sizeof cmd, "'%s' bake '%s' --out '%s' --no-plan --log-json 2> '%s' > /dev/null", bin, scene, bake, ev2);
    rc = system(cmd);
    CHECK_MSG(rc == 0, "%s -> %d", cmd, rc);
    snprintf(ev3, sizeof ev3, "%s/ev_cached.jsonl", tmp);
    snprintf(cmd, sizeof cmd,
             "env -u CUMULUS_CLOUD_CACHE -u CUMULUS_CLOUDS_ASYNC -u CUMULUS_GPU_BUDGET_MB CUMULUS_BAKE_DIR='%s' '%s' render '%s' "
             "--eye -3000,50,0 --look 0,1500,0 --size 64x36 --mode billboard --no-plan --out '%s/cli2.png' --log-json 2> '%s'",
             bake, bin, scene, tmp, ev3);
    rc = system(cmd);
    CHECK_MSG(rc == 0, "%s -> %d", cmd, rc);
    counts d = read_events(ev3);
    CHECK_EQ_INT(d.bad, 0);
    CHECK_EQ_INT(d.hit, 1);
    CHECK_EQ_INT(d.miss, 0);
    CHECK_EQ_INT(d.queued, 0);
    CHECK_EQ_INT(d.swapped, 10);
}

/* The GPU budget of the registered cloud source: 0.005 MiB holds 3 of the 9 layers of 32² (the
 * default la-rgtc layers: 1 392 bytes each with their mips, docs/sky_scale.md §1), so the bake's
 * uploads evict; a value that is not a number is refused. */
TEST(runtime_cli, gpu_budget_from_the_environment) {
    const char *bin = cu_test_cumulus_bin();
    CHECK_MSG(bin && *bin, "CUMULUS_BIN is not set");
    if (!bin || !*bin) return;
    const char *tmp = cu_test_tmpdir();
    char scene[1024], cmd[8192], ev[1024], err[1024];
    snprintf(scene, sizeof scene, "%s/cli_budget.json", tmp);
    FILE *f = fopen(scene, "wb");
    CHECK(f != NULL);
    if (!f) return;
    fputs(k_scene, f);
    fclose(f);
    snprintf(ev, sizeof ev, "%s/ev_budget.jsonl", tmp);
    snprintf(cmd, sizeof cmd,
             "env -u CUMULUS_BAKE_DIR -u CUMULUS_CLOUD_CACHE -u CUMULUS_CLOUDS_ASYNC CUMULUS_GPU_BUDGET_MB=0.005 '%s' render "
             "'%s' --eye -3000,50,0 --look 0,1500,0 --size 64x36 --mode billboard --no-plan --out '%s/cli_b.png' --log-json 2> '%s'",
             bin, scene, tmp, ev);
    int rc = system(cmd);
    CHECK_MSG(rc == 0, "%s -> %d", cmd, rc);
    counts c = read_events(ev);
    CHECK_EQ_INT(c.bad, 0);
    CHECK_EQ_INT(c.swapped, 10);
    CHECK_MSG(c.evicted >= 1, "texture-evicted: %d", c.evicted);
    snprintf(err, sizeof err, "%s/err_budget.txt", tmp);
    snprintf(cmd, sizeof cmd,
             "env -u CUMULUS_BAKE_DIR -u CUMULUS_CLOUD_CACHE -u CUMULUS_CLOUDS_ASYNC CUMULUS_GPU_BUDGET_MB=lots '%s' render "
             "'%s' --size 64x36 --mode billboard --no-plan --out '%s/cli_c.png' 2> '%s'",
             bin, scene, tmp, err);
    rc = system(cmd);
    CHECK_MSG(WIFEXITED(rc) && WEXITSTATUS(rc) == 2, "%s -> %d", cmd, rc);
    size_t n = 0;
    cu_error e = {0};
    char *text = cu_read_file(err, &n, 1 << 20, &e);
    CHECK_MSG(text && strstr(text, "CUMULUS_GPU_BUDGET_MB=lots"), "stderr: %s", text ? text : "(none)");
    free(text);
}

/* --gpu-budget MIB does what the environment does and overrides it: 0.005 MiB evicts, 0 (no
 * limit) wins over CUMULUS_GPU_BUDGET_MB=0.005 (nothing evicted), a non-number exits 2 naming the flag. */
TEST(runtime_cli, gpu_budget_flag) {
    const char *bin = cu_test_cumulus_bin();
    CHECK_MSG(bin && *bin, "CUMULUS_BIN is not set");
    if (!bin || !*bin) return;
    const char *tmp = cu_test_tmpdir();
    char scene[1024], cmd[8192], ev[1024], err[1024];
    snprintf(scene, sizeof scene, "%s/cli_budget_flag.json", tmp);
    FILE *f = fopen(scene, "wb");
    CHECK(f != NULL);
    if (!f) return;
    fputs(k_scene, f);
    fclose(f);
    const char *envs[2] = {"-u CUMULUS_GPU_BUDGET_MB", "CUMULUS_GPU_BUDGET_MB=0.005"};
    const char *flags[2] = {"--gpu-budget 0.005", "--gpu-budget 0"};
    for (int k = 0; k < 2; k++) {
        snprintf(ev, sizeof ev, "%s/ev_budget_flag%d.jsonl", tmp, k);
        snprintf(cmd, sizeof cmd,
                 "env -u CUMULUS_BAKE_DIR -u CUMULUS_CLOUD_CACHE -u CUMULUS_CLOUDS_ASYNC %s '%s' render '%s' --eye -3000,50,0 "
                 "--look 0,1500,0 --size 64x36 --mode billboard --no-plan %s --out '%s/cli_bf%d.png' --log-json 2> '%s'",
                 envs[k], bin, scene, flags[k], tmp, k, ev);
        int rc = system(cmd);
        CHECK_MSG(rc == 0, "%s -> %d", cmd, rc);
        counts c = read_events(ev);
        CHECK_EQ_INT(c.bad, 0);
        CHECK_EQ_INT(c.swapped, 10);
        if (k == 0) CHECK_MSG(c.evicted >= 1, "%s: texture-evicted %d", flags[k], c.evicted);
        else CHECK_MSG(c.evicted == 0, "%s over %s: texture-evicted %d", flags[k], envs[k], c.evicted);
    }
    snprintf(err, sizeof err, "%s/err_budget_flag.txt", tmp);
    snprintf(cmd, sizeof cmd, "'%s' render '%s' --size 64x36 --mode billboard --gpu-budget lots --out '%s/cli_bfx.png' 2> '%s'",
             bin, scene, tmp, err);
    int rc = system(cmd);
    CHECK_MSG(WIFEXITED(rc) && WEXITSTATUS(rc) == 2, "%s -> %d", cmd, rc);
    size_t n = 0;
    cu_error e = {0};
    char *text = cu_read_file(err, &n, 1 << 20, &e);
    CHECK_MSG(text && strstr(text, "--gpu-budget"), "stderr: %s", text ? text : "(none)");
    free(text);
}
