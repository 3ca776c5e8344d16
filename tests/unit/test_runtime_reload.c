/* test_runtime_reload.c — staleness, progressive bake and hot reload in the cloud run-time, headless (no window, no GPU): an
 * edit during a bake never shows the stale image (generations, cancellation by key, stale results
 * dropped and counted), a height move through the ECS is an edit and a horizontal one is not, the
 * progressive bake (pending → preview 64² → full), hot reload of the scene file (only the changed
 * cloud is rebaked; a malformed or half-written edit keeps the last good scene and logs
 * file:line:col), an edited PNG in a watched bake folder is re-read and shown, a reload whose cloud
 * count differs adds and removes clouds (only edited and added clouds bake, the others keep their
 * texture ids), a duplicate added by reload and then edited in place (the copy or the original;
 * with and without a plan that shows the copy with the original's set) stays drawn from its own
 * set, and the --log-json events of all of it. The run-time's update function (cu_clouds_update) is driven directly.
 * Clouds are tiny (views 8, resolution ≤ 128, voxels ≤ 32) so each case takes well under a second.
 */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "assets/events.h"
#include "billboard/cloud_runtime.h"
#include "cloud_bake/bake.h"
#include "core/util.h"
#include "jobs/jobs.h"
#include "plan/plan.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"shadows\": \"off\","
    " \"bake\": {\"views\": 8, \"resolution\": %d, \"voxels\": %d, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [200, 1500, -100], \"extinction\": %g,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]},"
    "  {\"name\": \"b\", \"position\": [-900, 1300, 700], \"extinction\": %g, \"yaw\": 30,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [300, 200, 250], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

static int scene_text(char *dst, size_t cap, int res, int vox, double ext_a, double ext_b) {
    return snprintf(dst, cap, k_scene, res, vox, ext_a, ext_b);
}

static bool load_scene(cu_scene *s, int res, int vox, double ext_a, double ext_b) {
    char text[4096];
    scene_text(text, sizeof text, res, vox, ext_a, ext_b);
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(s, text, strlen(text), "test", &err);
    CHECK_MSG(st == 0, "scene: %s", err.msg);
    return st == 0;
}

static bool write_text(const char *path, const char *text, size_t n) {
    FILE *f = fopen(path, "wb");
    if (!f) return false;
    bool ok = fwrite(text, 1, n, f) == n;
    return fclose(f) == 0 && ok;
}

static bool same_image(const cu_image *a, const cu_image *b) {
    return a && b && a->width == b->width && a->height == b->height &&
           memcmp(a->rgba, b->rgba, (size_t)a->width * (size_t)a->height * 4 * sizeof(float)) == 0;
}

/* One frame of the run-time: watchers, systems, deliveries. */
static void frame(cu_clouds *m, cu_world *w) {
    cu_clouds_update(m);
    cu_world_progress(w, 0.016);
    cu_jobs_dowork(0, 0);
}

/* The images of a fully baked module for one scene (the reference of "the new image"). */
typedef struct ref_set { cu_image img[10]; int n; } ref_set;

static bool bake_reference(const cu_scene *sc, int cloud, ref_set *r) {
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = sc, .keep_images = true});
    bool ok = m != NULL;
    cu_entity e = ok ? cu_clouds_spawn_one(m, cloud, NULL) : (cu_entity){0};
    ok = ok && e.id && cu_clouds_bake_all(m, w, 120);
    r->n = 8;
    for (int k = 0; ok && k < 10; k++) {
        const cu_image *im = cu_clouds_view_image(m, e, k);
        ok = im && cu_image_alloc(&r->img[k], im->width, im->height) == 0;
        if (ok) memcpy(r->img[k].rgba, im->rgba, (size_t)im->width * (size_t)im->height * 4 * sizeof(float));
    }
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    CHECK(ok);
    return ok;
}

static void ref_free(ref_set *r) {
    for (int k = 0; k < 10; k++) cu_image_free(&r->img[k]);
}

/* An edit while the cloud's views are being baked: the edit's generation is shown and only it;
 * the old generation's results that were in flight are dropped (counted), never shown. */
TEST(runtime_reload, edit_during_bake_never_shows_stale_image) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s0, s1;
    if (!load_scene(&s0, 48, 24, 0.01, 0.02) || !load_scene(&s1, 48, 24, 0.03, 0.02)) { cu_jobs_shutdown(); return; }
    ref_set old_r = {0}, new_r = {0};
    if (!bake_reference(&s0, 0, &old_r) || !bake_reference(&s1, 0, &new_r)) goto out;
    CHECK(!same_image(&old_r.img[0], &new_r.img[0])); /* the edit changes the image */
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s0, .keep_images = true, .inflight_per_cloud = 4});
    cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
    cu_clouds_set_observer(m, cu_v3_make(-3000, 0, 0), cu_v3_make(200, 1500, -100));
    /* bake until some views are in and more are in flight */
    int guard = 0;
    while (guard++ < 20000) {
        frame(m, w);
        cu_clouds_set_info si = cu_clouds_query_set(m, 0);
        if (si.ready >= 1 && cu_jobs_outstanding() >= 2) break;
        cu_jobs_flush(0.001);
    }
    CHECK(cu_clouds_query_set(m, 0).ready >= 1);
    CHECK(cu_jobs_outstanding() >= 1);
    uint32_t g0 = cu_clouds_query_set(m, 0).generation;
    CHECK_EQ_INT(cu_clouds_edit(m, 0, &s1.clouds[0]), 0);
    cu_clouds_set_info si = cu_clouds_query_set(m, 0);
    CHECK_EQ_INT((int)si.generation, (int)g0 + 1);
    CHECK_EQ_INT(si.state, CU_VIEWS_PENDING); /* the old views are gone at once */
    for (int k = 0; k < 10; k++) CHECK(cu_clouds_view_image(m, e, k) == NULL);
    /* every frame until full: whatever is shown is the new generation's image, never the old */
    int stale_seen = 0, shown = 0;
    for (guard = 0; guard < 40000; guard++) {
        frame(m, w);
        for (int k = 0; k < 10; k++) {
            const cu_image *im = cu_clouds_view_image(m, e, k);
            if (!im) continue;
            shown++;
            if (same_image(im, &old_r.img[k]) || !same_image(im, &new_r.img[k])) stale_seen++;
        }
        if (cu_clouds_query_set(m, 0).state == CU_VIEWS_FULL) break;
        cu_jobs_flush(0.001);
    }
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_FULL);
    CHECK(shown > 0);
    CHECK_EQ_INT(stale_seen, 0);
    cu_clouds_stats st = cu_clouds_query_stats(m);
    CHECK_MSG(st.stale_dropped >= 1, "stale_dropped %llu", (unsigned long long)st.stale_dropped);
    CHECK(st.edits == 1);
    printf("edit during bake: %llu stale result(s) dropped, %llu job(s) cancelled by key\n",
           (unsigned long long)st.stale_dropped, (unsigned long long)st.cancelled);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
out:
    ref_free(&old_r);
    ref_free(&new_r);
    cu_scene_free(&s0);
    cu_scene_free(&s1);
    cu_jobs_shutdown();
}

/* A change notification on the Cloud component: a new height is an edit (new generation), a
 * horizontal move is not (the images do not depend on it). */
TEST(runtime_reload, cloud_component_height_change_is_an_edit) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1})) { CHECK(0); return; }
    cu_scene s0;
    if (!load_scene(&s0, 24, 16, 0.01, 0.02)) { cu_jobs_shutdown(); return; }
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s0, .keep_images = true});
    cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
    CHECK(cu_clouds_bake_all(m, w, 60));
    /* an instance spawned at another height shares the set: not an edit */
    cu_entity inst = cu_clouds_spawn_one(m, 0, (double[3]){5000, 2500, 0});
    CHECK(inst.id != 0);
    cu_world_progress(w, 0);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 0);
    cu_component cc = cu_clouds_query_components(m).cloud;
    cu_cloud_c c = *(const cu_cloud_c *)cu_get(w, e, cc);
    c.center[0] += 500;
    cu_set(w, e, cc, &c);
    cu_world_progress(w, 0);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 0);
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_FULL);
    c.center[1] += 300;
    cu_set(w, e, cc, &c);
    cu_world_progress(w, 0);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 1);
    CHECK(cu_clouds_bake_all(m, w, 60));
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_FULL);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&s0);
    cu_jobs_shutdown();
}

/* Progressive: pending → preview (64² front views) → full, each state only after the one before,
 * the preview on show before the full images. */
TEST(runtime_reload, progressive_preview_then_full) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1})) { CHECK(0); return; }
    cu_scene s0;
    if (!load_scene(&s0, 128, 32, 0.01, 0.02)) { cu_jobs_shutdown(); return; }
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s0, .keep_images = true, .progressive = true,
                                                         .preview_voxels = 16, .inflight_per_cloud = 2});
    cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
    cu_clouds_set_observer(m, cu_v3_make(-3000, 0, 0), cu_v3_make(200, 1500, -100));
    int seq[8], ns = 0, last = -1, preview_frames = 0, small_seen = 0;
    for (int guard = 0; guard < 40000; guard++) {
        frame(m, w);
        const cu_cloud_views_c *v = cu_get(w, e, cu_clouds_query_components(m).views);
        int st = v ? v->state : -1;
        if (st != last && ns < 8) seq[ns++] = st;
        last = st;
        if (st == CU_VIEWS_PREVIEW) {
            preview_frames++;
            for (int k = 0; k < 8; k++) {
                const cu_image *im = cu_clouds_view_image(m, e, k);
                small_seen += im && im->width == 64;
            }
        }
        if (st == CU_VIEWS_FULL) break;
        cu_jobs_flush(0.001);
    }
    CHECK(ns == 3);
    if (ns == 3) {
        CHECK_EQ_INT(seq[0], CU_VIEWS_PENDING);
        CHECK_EQ_INT(seq[1], CU_VIEWS_PREVIEW);
        CHECK_EQ_INT(seq[2], CU_VIEWS_FULL);
    }
    CHECK(preview_frames > 0);
    CHECK(small_seen > 0); /* the 64² preview was on show */
    cu_clouds_set_info si = cu_clouds_query_set(m, 0);
    CHECK(si.t_preview > 0 && si.t_full > si.t_preview);
    CHECK_EQ_INT(si.previews, 0);
    for (int k = 0; k < 8; k++) {
        const cu_image *im = cu_clouds_view_image(m, e, k);
        CHECK(im && im->width == 128);
    }
    cu_clouds_stats st = cu_clouds_query_stats(m);
    CHECK(st.previews >= 1 && st.fulls >= 10);
    printf("progressive: full %.1f ms after the preview (%llu preview views)\n", 1000 * (si.t_full - si.t_preview),
           (unsigned long long)st.previews);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&s0);
    cu_jobs_shutdown();
}

/* Poll the run-time until pred or 3 s. */
static bool poll_until(cu_clouds *m, cu_world *w, bool (*pred)(cu_clouds *), int max_ms) {
    for (int t = 0; t < max_ms; t += 5) {
        frame(m, w);
        if (pred(m)) return true;
        cu_test_sleep_ms(5);
    }
    return false;
}
static bool reloaded(cu_clouds *m) { return cu_clouds_query_stats(m).reloads >= 1; }
static bool reload_failed(cu_clouds *m) { return cu_clouds_query_stats(m).reload_failed >= 1; }
static bool reloaded2(cu_clouds *m) { return cu_clouds_query_stats(m).reloads >= 2; }
static bool file_swapped(cu_clouds *m) { return cu_clouds_query_stats(m).files_swapped >= 1; }

/* JSON lines of the events (--log-json), collected through the log sink. */
typedef struct ev_log { char *text; size_t len, cap; } ev_log;
static void ev_sink(cu_log_level level, const char *tag, const char *msg, void *user) {
    (void)level;
    ev_log *l = user;
    char line[4096];
    int n = snprintf(line, sizeof line, "%s %s\n", tag, msg);
    if (n <= 0) return;
    if (l->len + (size_t)n + 1 > l->cap) {
        size_t cap = (l->cap + (size_t)n + 1) * 2;
        char *t = realloc(l->text, cap);
        if (!t) return;
        l->text = t;
        l->cap = cap;
    }
    memcpy(l->text + l->len, line, (size_t)n + 1);
    l->len += (size_t)n;
}

/* Count JSON event lines named name (and, when cloud is not NULL, with that "cloud"); every
 * EVENT line must parse as an object. */
static int count_events(const ev_log *l, const char *name, const char *cloud, int *bad) {
    int n = 0;
    const char *p = l->text ? l->text : "";
    while (*p) {
        const char *eol = strchr(p, '\n');
        size_t len = eol ? (size_t)(eol - p) : strlen(p);
        if (len > 6 && !strncmp(p, "EVENT ", 6)) {
            cJSON *o = cJSON_ParseWithLength(p + 6, len - 6);
            if (!cJSON_IsObject(o)) (*bad)++;
            const cJSON *ev = cJSON_GetObjectItemCaseSensitive(o, "event");
            const cJSON *c = cJSON_GetObjectItemCaseSensitive(o, "cloud");
            if (cJSON_IsString(ev) && !strcmp(ev->valuestring, name) &&
                (!cloud || (cJSON_IsString(c) && !strcmp(c->valuestring, cloud))))
                n++;
            cJSON_Delete(o);
        }
        p += len + (eol ? 1 : 0);
    }
    return n;
}

/* Hot reload of the scene file: only the edited cloud is rebaked; a malformed edit keeps the last
 * good scene and says file:line:col; a half-written file is retried and then taken. Followed
 * through the JSON events. */
TEST(runtime_reload, scene_file_reload_rebakes_only_changed) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    char path[1024], text[4096];
    snprintf(path, sizeof path, "%s/reload_scene.json", cu_test_tmpdir());
    int n = scene_text(text, sizeof text, 24, 16, 0.01, 0.02);
    CHECK(write_text(path, text, (size_t)n));
    cu_scene s0;
    cu_error err = {0};
    CHECK_MSG(cu_scene_load_file(&s0, path, &err) == 0, "%s", err.msg);
    ev_log log = {0};
    cu_log_set_json(true);
    cu_log_set_sink(ev_sink, &log);
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s0, .keep_images = true});
    cu_entity ea = cu_clouds_spawn_one(m, 0, NULL), eb = cu_clouds_spawn_one(m, 1, NULL);
    CHECK_EQ_INT(cu_clouds_watch_scene(m, path, &err), 0);
    CHECK(cu_clouds_bake_all(m, w, 60));
    const cu_image *a_before = cu_clouds_view_image(m, ea, 0);
    ref_set a_keep = {0};
    if (a_before && !cu_image_alloc(&a_keep.img[0], a_before->width, a_before->height))
        memcpy(a_keep.img[0].rgba, a_before->rgba, (size_t)a_before->width * (size_t)a_before->height * 4 * sizeof(float));
    int bad = 0;
    int queued_a0 = count_events(&log, "bake-queued", "a", &bad);
    CHECK(queued_a0 > 0 && count_events(&log, "bake-done", "a", &bad) > 0 &&
          count_events(&log, "texture-swapped", "b", &bad) > 0);

    /* 1. edit cloud b only */
    cu_test_sleep_ms(20);
    n = scene_text(text, sizeof text, 24, 16, 0.01, 0.05);
    CHECK(write_text(path, text, (size_t)n));
    CHECK(poll_until(m, w, reloaded, 3000));
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 0);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 1).generation, 1);
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_FULL); /* a keeps its views */
    CHECK(same_image(cu_clouds_view_image(m, ea, 0), &a_keep.img[0]));
    CHECK(cu_clouds_bake_all(m, w, 60));
    CHECK(cu_clouds_view_image(m, eb, 0) != NULL);
    CHECK_EQ_INT(count_events(&log, "bake-queued", "a", &bad), queued_a0); /* nothing of a rebaked */
    CHECK_EQ_INT(count_events(&log, "reload", NULL, &bad), 1);

    /* 2. a malformed edit: the last good scene stays, the error names file:line:col */
    cu_test_sleep_ms(20);
    const char *broken = "{\"version\": 1,\n  \"clouds\": [ {\"name\": \"a\", ]\n}\n";
    CHECK(write_text(path, broken, strlen(broken)));
    cu_test_capture_begin();
    bool failed = poll_until(m, w, reload_failed, 3000);
    char cap[4096];
    snprintf(cap, sizeof cap, "%s", cu_test_capture_text());
    cu_test_capture_end();
    cu_log_set_sink(ev_sink, &log);
    CHECK(failed);
    char want[1200];
    snprintf(want, sizeof want, "RELOAD: %s:", path);
    CHECK_MSG(strstr(cap, want) != NULL, "log: %s", cap);
    const char *pos = strstr(cap, want);
    int line = 0, col = 0;
    if (pos) sscanf(pos + strlen(want), "%d:%d", &line, &col);
    CHECK_MSG(line == 2 && col > 0, "line %d col %d in: %s", line, col, cap);
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_FULL);
    CHECK_EQ_INT(cu_clouds_query_set(m, 1).state, CU_VIEWS_FULL);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 1).generation, 1);

    /* 3. a file still being written (half of it), then complete: retried, then taken */
    n = scene_text(text, sizeof text, 24, 16, 0.04, 0.05);
    CHECK(write_text(path, text, (size_t)n / 2));
    for (int i = 0; i < 10; i++) { frame(m, w); cu_test_sleep_ms(5); }
    CHECK_EQ_INT((int)cu_clouds_query_stats(m).reloads, 1);
    cu_test_sleep_ms(20);
    CHECK(write_text(path, text, (size_t)n));
    CHECK(poll_until(m, w, reloaded2, 3000));
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 1); /* a changed this time */
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 1).generation, 1); /* b did not */
    CHECK(cu_clouds_bake_all(m, w, 60));
    CHECK(count_events(&log, "reload-failed", NULL, &bad) >= 1);
    CHECK(count_events(&log, "cloud-edited", "b", &bad) == 1);
    CHECK_EQ_INT(bad, 0);
    cu_log_set_sink(NULL, NULL);
    cu_log_set_json(false);
    free(log.text);
    ref_free(&a_keep);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&s0);
    cu_jobs_shutdown();
}

/* An edited PNG in a watched bake folder is re-read and shown (its view only). */
TEST(runtime_reload, edited_png_in_bake_dir_is_shown) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s0;
    if (!load_scene(&s0, 24, 16, 0.01, 0.02)) { cu_jobs_shutdown(); return; }
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/reload_bake", cu_test_tmpdir());
    cu_bake_report rep;
    cu_error err = {0};
    CHECK_MSG(cu_bake_scene(&(cu_bake_desc){.scene = &s0, .out_dir = dir, .threads = 2}, &rep, &err) == 0, "bake: %s", err.msg);
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s0, .keep_images = true, .no_bake = true});
    cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
    int loaded = 0;
    CHECK_EQ_INT(cu_clouds_load_manifest(m, dir, &loaded, &err), 0);
    CHECK_EQ_INT(loaded, 2);
    CHECK_EQ_INT(cu_clouds_watch_bake_dir(m, dir, &err), 0);
    for (int i = 0; i < 5; i++) { frame(m, w); cu_test_sleep_ms(5); }
    /* find view 3's file in the manifest and overwrite it with a solid colour */
    char mpath[1200];
    snprintf(mpath, sizeof mpath, "%s/manifest.json", dir);
    size_t len = 0;
    char *mt = cu_read_file(mpath, &len, 1 << 24, &err);
    cJSON *root = mt ? cJSON_ParseWithLength(mt, len) : NULL;
    free(mt);
    const cJSON *c0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "clouds"), 0);
    const cJSON *v3 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(c0, "views"), 3);
    const cJSON *file = cJSON_GetObjectItemCaseSensitive(v3, "file");
    CHECK(cJSON_IsString(file));
    const cu_image *before = cu_clouds_view_image(m, e, 3);
    int W = before ? before->width : 24, H = before ? before->height : 24;
    const cu_image *other = cu_clouds_view_image(m, e, 2);
    float other_px = other ? other->rgba[4 * (W * H / 2) + 3] : -1;
    if (cJSON_IsString(file)) {
        char fp[2048];
        snprintf(fp, sizeof fp, "%s/%s", dir, file->valuestring);
        cu_image img = {0};
        CHECK(cu_image_alloc(&img, W, H) == 0);
        for (int p = 0; p < W * H; p++) {
            img.rgba[4 * p + 0] = 0.5f; img.rgba[4 * p + 1] = 0; img.rgba[4 * p + 2] = 0; img.rgba[4 * p + 3] = 1;
        }
        cu_test_sleep_ms(20);
        CHECK(cu_image_write_png(&img, fp, &err) == 0);
        cu_image_free(&img);
        CHECK(poll_until(m, w, file_swapped, 3000));
    }
    cJSON_Delete(root);
    const cu_image *after = cu_clouds_view_image(m, e, 3);
    CHECK(after != NULL);
    if (after) {
        double red = after->rgba[4 * (W * H / 2) + 0], green = after->rgba[4 * (W * H / 2) + 1];
        CHECK_NEAR(red, 0.5, 0.01);
        CHECK_NEAR(green, 0.0, 1e-6);
    }
    const cu_image *o2 = cu_clouds_view_image(m, e, 2);
    CHECK(o2 && o2->rgba[4 * (W * H / 2) + 3] == other_px); /* the others stay */
    CHECK_EQ_INT((int)cu_clouds_query_stats(m).files_swapped, 1);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&s0);
    cu_jobs_shutdown();
}

/* Destroying while edits leave stale jobs in flight: every job is delivered, nothing leaks (ASan). */
TEST(runtime_reload, destroy_with_stale_jobs_in_flight) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s0, s1;
    if (!load_scene(&s0, 32, 20, 0.01, 0.02) || !load_scene(&s1, 32, 20, 0.03, 0.04)) { cu_jobs_shutdown(); return; }
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s0, .progressive = true, .preview_resolution = 16});
    cu_clouds_spawn(m);
    for (int i = 0; i < 30; i++) {
        frame(m, w);
        if (i % 3 == 0) cu_clouds_edit(m, i % 2, &(i % 6 < 3 ? s1 : s0).clouds[i % 2]);
        cu_jobs_flush(0.002);
    }
    CHECK(cu_clouds_query_stats(m).edits == 10);
    cu_clouds_destroy(m);
    CHECK_EQ_INT(cu_jobs_outstanding(), 0);
    cu_world_destroy(w);
    cu_scene_free(&s0);
    cu_scene_free(&s1);
    cu_jobs_shutdown();
}

/* ---- a reload whose cloud count differs (the editor's per-cloud rebake) -------------------------- */

/* A GPU that hands out ids and records which were destroyed (no GL needed). */
typedef struct fake_gpu { uint32_t next; uint32_t destroyed[4096]; int ndestroyed; } fake_gpu;
static uint32_t fake_layer(void *user, const cu_image *img) {
    (void)img;
    return ++((fake_gpu *)user)->next;
}
static uint32_t fake_shadow(void *user, const float *lit, int w, int h) {
    (void)lit; (void)w; (void)h;
    return ++((fake_gpu *)user)->next;
}
static bool fake_shadow_update(void *user, uint32_t id, const float *lit) {
    (void)user; (void)id; (void)lit;
    return true;
}
static void fake_destroy(void *user, uint32_t id) {
    fake_gpu *g = user;
    if (g->ndestroyed < 4096) g->destroyed[g->ndestroyed++] = id;
}
static bool fake_was_destroyed(const fake_gpu *g, uint32_t id) {
    for (int i = 0; i < g->ndestroyed; i++)
        if (g->destroyed[i] == id) return true;
    return false;
}

/* A scene of the named clouds; cloud k of the list has extinction ext[k] and sits at x = 900·k. */
static bool load_named(cu_scene *s, int n, const char *const *names, const double *ext) {
    char text[8192];
    int len = snprintf(text, sizeof text,
                       "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]}, \"shadows\": \"physical\","
                       " \"terrain\": {\"seed\": 3, \"size\": 8000, \"resolution\": 65, \"height\": 200},"
                       " \"bake\": {\"views\": 8, \"resolution\": 24, \"voxels\": 16, \"orders\": 2, \"pattern_radius\": 2},"
                       " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}, \"clouds\": [");
    for (int k = 0; k < n; k++)
        len += snprintf(text + len, sizeof text - (size_t)len,
                        "%s{\"name\": \"%s\", \"position\": [%d, 1500, 0], \"extinction\": %g, \"ellipsoids\": [{\"center\": [0, 0, 0],"
                        " \"radii\": [300, 200, 250], \"density_center\": 1, \"density_surface\": 0.3}]}",
                        k ? ", " : "", names[k], 900 * k, ext[k]);
    snprintf(text + len, sizeof text - (size_t)len, "]}");
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(s, text, strlen(text), "test", &err);
    CHECK_MSG(st == 0, "scene: %s", err.msg);
    return st == 0;
}

/* The entity showing scene cloud i (the one at its scene position). */
static cu_entity entity_of(cu_clouds *m, cu_world *w, int i) {
    cu_clouds_components c = cu_clouds_query_components(m);
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {c.cloud}});
    cu_entity r = {0};
    while (cu_iter_next(&it)) {
        const cu_cloud_c *cc = cu_iter_column(&it, 0);
        for (int k = 0; k < it.count; k++)
            if (cc[k].scene_index == i) r = it.entities[k];
    }
    return r;
}

/* a, b, c running; the new scene removes b, edits c, adds d: only c and d bake (bake-queued
 * events), a keeps its textures (same ids) and its entity, b's entity and textures go, c's
 * entity is renumbered; a rename with the same hash keeps the views; a cloud removed while its
 * bake is in flight is dropped cleanly. */
TEST(runtime_reload, different_cloud_count_adds_and_removes_clouds) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    static fake_gpu gpu;
    memset(&gpu, 0, sizeof gpu);
    const char *n0[] = {"a", "b", "c"}, *n1[] = {"a", "c", "d"}, *n2[] = {"a2", "c", "d"}, *n3[] = {"a2", "c", "d", "e"};
    const double e0[] = {0.01, 0.02, 0.03}, e1[] = {0.01, 0.05, 0.045}, e3[] = {0.01, 0.05, 0.045, 0.04};
    cu_scene s0, s1, s2, s3;
    if (!load_named(&s0, 3, n0, e0) || !load_named(&s1, 3, n1, e1) || !load_named(&s2, 3, n2, e1) ||
        !load_named(&s3, 4, n3, e3)) { cu_jobs_shutdown(); return; }
    ev_log log = {0};
    cu_log_set_json(true);
    cu_log_set_sink(ev_sink, &log);
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s0, .gpu = {fake_layer, fake_shadow, fake_shadow_update,
                                                                                fake_destroy, &gpu}});
    CHECK_EQ_INT(cu_clouds_spawn(m), 3);
    CHECK(cu_clouds_bake_all(m, w, 60));
    cu_entity ea = entity_of(m, w, 0), eb = entity_of(m, w, 1), ec = entity_of(m, w, 2);
    uint32_t ta[9], tb[9];
    for (int k = 0; k < 9; k++) {
        ta[k] = cu_clouds_view_texture(m, ea, k);
        tb[k] = cu_clouds_view_texture(m, eb, k);
        CHECK(ta[k] != 0 && tb[k] != 0);
    }
    uint64_t shadow_v0 = cu_clouds_query_shadow(m).version;
    int bad = 0;
    int qa = count_events(&log, "bake-queued", "a", &bad), qb = count_events(&log, "bake-queued", "b", &bad);
    int qc = count_events(&log, "bake-queued", "c", &bad);
    CHECK(qa > 0 && qb > 0 && qc > 0);

    /* 1. b removed, c edited, d added */
    int changed = -1;
    cu_error err = {0};
    CHECK_EQ_INT(cu_clouds_reload_scene(m, &s1, &changed, &err), 0);
    CHECK_EQ_INT(changed, 2);
    cu_clouds_stats st = cu_clouds_query_stats(m);
    CHECK_EQ_INT((int)st.clouds_added, 1);
    CHECK_EQ_INT((int)st.clouds_removed, 1);
    CHECK(cu_entity_alive(w, ea) && !cu_entity_alive(w, eb) && cu_entity_alive(w, ec));
    CHECK_EQ_INT(cu_component_count(w, cu_clouds_query_components(m).views), 3);
    const cu_cloud_c *cc = cu_get(w, ec, cu_clouds_query_components(m).cloud);
    CHECK(cc && cc->scene_index == 1); /* c is scene cloud 1 now */
    for (int k = 0; k < 9; k++) {
        CHECK_EQ_INT((int)cu_clouds_view_texture(m, ea, k), (int)ta[k]);
        CHECK(fake_was_destroyed(&gpu, tb[k]));
        CHECK(!fake_was_destroyed(&gpu, ta[k]));
    }
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 0);
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_FULL);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 1).generation, 1);
    CHECK_EQ_INT(cu_clouds_query_set(m, 2).state, CU_VIEWS_PENDING);
    CHECK(cu_clouds_query_set(m, 2).t_edit > 0);
    CHECK(cu_clouds_bake_all(m, w, 60));
    cu_entity ed = entity_of(m, w, 2);
    CHECK(ed.id != 0 && cu_clouds_view_texture(m, ed, 0) != 0);
    CHECK_EQ_INT(count_events(&log, "bake-queued", "a", &bad), qa); /* a: nothing baked */
    CHECK_EQ_INT(count_events(&log, "bake-queued", "b", &bad), qb);
    CHECK(count_events(&log, "bake-queued", "c", &bad) > qc);
    int qd = count_events(&log, "bake-queued", "d", &bad);
    CHECK(qd > 0);
    CHECK(cu_clouds_query_shadow(m).version > shadow_v0); /* the casters changed */
    cu_clouds_textures tx = cu_clouds_query_textures(m);
    CHECK_EQ_INT(tx.layers, 3 * 9);

    /* 2. a renamed, nothing else: its views stay, nothing bakes */
    CHECK_EQ_INT(cu_clouds_reload_scene(m, &s2, &changed, &err), 0);
    CHECK_EQ_INT(changed, 0);
    CHECK(cu_entity_alive(w, ea));
    for (int k = 0; k < 9; k++) CHECK_EQ_INT((int)cu_clouds_view_texture(m, ea, k), (int)ta[k]);
    CHECK(cu_clouds_bake_all(m, w, 60));
    CHECK_EQ_INT(count_events(&log, "bake-queued", "a2", &bad), 0);

    /* 3. e added, its bake started, then removed again while jobs are in flight */
    CHECK_EQ_INT(cu_clouds_reload_scene(m, &s3, &changed, &err), 0);
    CHECK_EQ_INT(changed, 1);
    cu_world_progress(w, 0.016); /* dispatch (prepare submitted), nothing delivered yet */
    CHECK(cu_jobs_outstanding() > 0);
    CHECK_EQ_INT(cu_clouds_reload_scene(m, &s2, &changed, &err), 0);
    CHECK_EQ_INT(changed, 0);
    CHECK(cu_clouds_bake_all(m, w, 60));
    cu_jobs_flush(10);
    for (int i = 0; i < 3; i++) frame(m, w);
    CHECK_EQ_INT(cu_jobs_outstanding(), 0);
    CHECK_EQ_INT(cu_component_count(w, cu_clouds_query_components(m).views), 3);
    CHECK_EQ_INT(cu_clouds_query_textures(m).layers, 3 * 9);
    CHECK(count_events(&log, "cloud-edited", "e", &bad) == 2); /* added, removed */

    /* 4. every cloud removed, then all added again: nothing left over, then a full sky again */
    cu_scene s4;
    if (load_named(&s4, 0, n0, e0)) {
        CHECK_EQ_INT(cu_clouds_reload_scene(m, &s4, &changed, &err), 0);
        CHECK_EQ_INT(changed, 0);
        CHECK_EQ_INT(cu_component_count(w, cu_clouds_query_components(m).views), 0);
        CHECK_EQ_INT(cu_clouds_query_textures(m).layers, 0);
        for (int i = 0; i < 3; i++) frame(m, w);
        const cu_cloud_quad *q;
        CHECK_EQ_INT(cu_clouds_quads(m, &q), 0);
        CHECK_EQ_INT(cu_clouds_reload_scene(m, &s1, &changed, &err), 0);
        CHECK_EQ_INT(changed, 3);
        CHECK(cu_clouds_bake_all(m, w, 60));
        CHECK_EQ_INT(cu_component_count(w, cu_clouds_query_components(m).views), 3);
        CHECK_EQ_INT(cu_clouds_query_textures(m).layers, 3 * 9);
        cu_scene_free(&s4);
    }
    CHECK_EQ_INT(bad, 0);
    cu_log_set_sink(NULL, NULL);
    cu_log_set_json(false);
    free(log.text);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&s0);
    cu_scene_free(&s1);
    cu_scene_free(&s2);
    cu_scene_free(&s3);
    cu_jobs_shutdown();
}

/* ---- a duplicate added by a reload, then an in-place edit of the copy or of the original -------- */

/* The quad drawn at world x (within 1 m), NULL when none is. */
static const cu_cloud_quad *quad_at(const cu_cloud_quad *q, int n, double x) {
    for (int i = 0; i < n; i++)
        if (fabs(q[i].center[0] - x) < 1) return &q[i];
    return NULL;
}

/* The editor's Ctrl+D, R path (app/cmd_edit.c source_apply): "a" running and baked; a reload adds
 * "a_1", an identical copy (same content, hence the same bake hash but for nothing) 900 m away;
 * once baked, cu_clouds_edit turns the copy by 30°, and later the original. After each bake both
 * clouds must be drawn, each from layer textures of its own set: an edit of one of them must
 * neither leave the copy without an entity, set or texture (ready_ring 0, Blend not visible, layer
 * id 0: no quad) nor make it show the other's images. */
TEST(runtime_reload, duplicate_then_edit_keeps_both_drawn) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    static fake_gpu gpu;
    memset(&gpu, 0, sizeof gpu);
    const char *n0[] = {"a"}, *n1[] = {"a", "a_1"};
    const double ext[] = {0.01, 0.01};
    cu_scene s0, s1;
    if (!load_named(&s0, 1, n0, ext) || !load_named(&s1, 2, n1, ext)) { cu_jobs_shutdown(); return; }
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s0, .gpu = {fake_layer, fake_shadow, fake_shadow_update,
                                                                                fake_destroy, &gpu}});
    CHECK(m != NULL);
    if (!m) { cu_world_destroy(w); cu_scene_free(&s0); cu_scene_free(&s1); cu_jobs_shutdown(); return; }
    cu_clouds_set_observer(m, cu_v3_make(-3000, 50, 0), cu_v3_make(450, 1500, 0));
    CHECK_EQ_INT(cu_clouds_spawn(m), 1);
    CHECK(cu_clouds_bake_all(m, w, 60));

    /* 1. the duplicate arrives by reload (a cloud added by name) and is baked as its own set */
    int changed = -1;
    cu_error err = {0};
    CHECK_EQ_INT(cu_clouds_reload_scene(m, &s1, &changed, &err), 0);
    CHECK_EQ_INT(changed, 1);
    CHECK(cu_clouds_bake_all(m, w, 60));
    frame(m, w);
    const cu_cloud_quad *q;
    int n = cu_clouds_quads(m, &q);
    CHECK_EQ_INT(n, 2);
    CHECK(quad_at(q, n, 0) && quad_at(q, n, 900));

    /* 2. the copy turned in place: generation 1 of set 1, drawn from its new textures */
    cu_cloud_desc d;
    CHECK(cu_reflect_copy(&cu_type_cloud, &d, &s1.clouds[1]));
    d.yaw = 30;
    CHECK_EQ_INT(cu_clouds_edit(m, 1, &d), 0);
    cu_reflect_free(&cu_type_cloud, &d);
    CHECK(cu_clouds_bake_all(m, w, 60));
    frame(m, w);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 1).generation, 1);
    CHECK_EQ_INT(cu_clouds_query_set(m, 1).state, CU_VIEWS_FULL);
    CHECK_EQ_INT(cu_clouds_incomplete(m), 0);
    cu_entity ea = entity_of(m, w, 0), ec = entity_of(m, w, 1);
    CHECK(ea.id && ec.id && ea.id != ec.id);
    cu_clouds_components cc = cu_clouds_query_components(m);
    const cu_blend_c *bc = ec.id ? cu_get(w, ec, cc.blend) : NULL;
    const cu_cloud_c *ccopy = ec.id ? cu_get(w, ec, cc.cloud) : NULL;
    CHECK(bc && bc->visible);
    CHECK(ccopy && ccopy->center[0] == 900 && ccopy->center[1] == 1500);
    uint32_t tc[9];
    for (int k = 0; k < 9; k++) {
        tc[k] = cu_clouds_view_texture(m, ec, k);
        CHECK(tc[k] != 0);
        CHECK(tc[k] != cu_clouds_view_texture(m, ea, k)); /* its own images, not the original's */
    }
    n = cu_clouds_quads(m, &q);
    CHECK_EQ_INT(n, 2);
    const cu_cloud_quad *qa = quad_at(q, n, 0), *qc = quad_at(q, n, 900);
    CHECK(qa && qc);
    for (int k = 0; qc && k < 3; k++) {
        CHECK(qc->layers[k].id != 0);
        bool own = false; /* a ring view of the copy's set (generation 1) */
        for (int s = 0; s < 8; s++) own |= qc->layers[k].id == tc[s];
        CHECK(own);
    }

    /* 3. then the original edited: the copy keeps its entity, place and textures, both drawn */
    CHECK(cu_reflect_copy(&cu_type_cloud, &d, &s1.clouds[0]));
    d.yaw = 45;
    CHECK_EQ_INT(cu_clouds_edit(m, 0, &d), 0);
    cu_reflect_free(&cu_type_cloud, &d);
    CHECK(cu_clouds_bake_all(m, w, 60));
    frame(m, w);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 1);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 1).generation, 1);
    CHECK_EQ_INT(cu_clouds_incomplete(m), 0);
    CHECK(cu_entity_alive(w, ec) && entity_of(m, w, 1).id == ec.id);
    ccopy = cu_get(w, ec, cc.cloud);
    CHECK(ccopy && ccopy->center[0] == 900);
    for (int k = 0; k < 9; k++) {
        CHECK_EQ_INT((int)cu_clouds_view_texture(m, ec, k), (int)tc[k]);
        CHECK(!fake_was_destroyed(&gpu, tc[k]));
    }
    n = cu_clouds_quads(m, &q);
    CHECK_EQ_INT(n, 2);
    qa = quad_at(q, n, 0);
    qc = quad_at(q, n, 900);
    CHECK(qa && qc && qa->layers[0].id != 0 && qc->layers[0].id != 0);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&s0);
    cu_scene_free(&s1);
    cu_jobs_shutdown();
}

/* The same two clouds under a plan that shows the copy with the original's set (plan source 0,
 * ring_phi0 0: cu_clouds_spawn gives the copy an entity of set 0 at its own position): an in-place
 * edit of either one (cu_clouds_edit), or a reload that turns or moves the copy, ends the share —
 * the copy must be drawn from its own, baked set where the scene puts it, the edit must complete
 * (not a set without entity left pending), and an edit of the original must not change the copy's
 * picture. */
TEST(runtime_reload, plan_shared_duplicate_edit_unshares) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    static fake_gpu gpu;
    memset(&gpu, 0, sizeof gpu);
    const char *n1[] = {"a", "a_1"};
    const double ext[] = {0.01, 0.01};
    cu_scene s1;
    if (!load_named(&s1, 2, n1, ext)) { cu_jobs_shutdown(); return; }
    cu_plan_cloud pc[2];
    memset(pc, 0, sizeof pc);
    for (int i = 0; i < 2; i++) {
        pc[i].products = i == 0 ? CU_PLAN_ALL : 0;
        pc[i].source = i == 0 ? -1 : 0;
        pc[i].visible = pc[i].casts_shadow = true;
    }
    cu_plan plan;
    memset(&plan, 0, sizeof plan);
    plan.cloud_count = 2;
    plan.clouds = pc;
    cu_scene s2, s3; /* the copy turned by 30°; the copy moved to x = 1300 */
    if (!cu_reflect_copy(&cu_type_scene, &s2, &s1)) { CHECK(0); cu_scene_free(&s1); cu_jobs_shutdown(); return; }
    if (!cu_reflect_copy(&cu_type_scene, &s3, &s1)) { CHECK(0); cu_scene_free(&s1); cu_scene_free(&s2); cu_jobs_shutdown(); return; }
    s2.clouds[1].yaw = 30;
    s3.clouds[1].position[0] = 1300;
    /* 0: cu_clouds_edit of the copy; 1: of the original; 2: reload turning the copy; 3: moving it */
    for (int pass = 0; pass < 4; pass++) {
        memset(&gpu, 0, sizeof gpu);
        cu_world *w = cu_world_make(NULL);
        cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s1, .plan = &plan,
                                                              .gpu = {fake_layer, fake_shadow, fake_shadow_update, fake_destroy, &gpu}});
        CHECK(m != NULL);
        if (!m) { cu_world_destroy(w); break; }
        cu_clouds_set_observer(m, cu_v3_make(-3000, 50, 0), cu_v3_make(450, 1500, 0));
        CHECK_EQ_INT(cu_clouds_spawn(m), 2);
        CHECK(cu_clouds_bake_all(m, w, 60));
        frame(m, w);
        const cu_cloud_quad *q;
        int n = cu_clouds_quads(m, &q);
        CHECK_EQ_INT(n, 2);
        const cu_cloud_quad *qc = quad_at(q, n, 900);
        uint32_t before = qc ? qc->layers[0].id : 0;
        CHECK(before != 0);
        if (pass < 2) {
            int ei = pass == 0 ? 1 : 0;
            cu_cloud_desc d;
            CHECK(cu_reflect_copy(&cu_type_cloud, &d, &s1.clouds[ei]));
            d.yaw = 30;
            CHECK_EQ_INT(cu_clouds_edit(m, ei, &d), 0);
            cu_reflect_free(&cu_type_cloud, &d);
        } else {
            int changed = -1;
            cu_error err = {0};
            CHECK_EQ_INT(cu_clouds_reload_scene(m, pass == 2 ? &s2 : &s3, &changed, &err), 0);
        }
        const double xc = pass == 3 ? 1300 : 900;
        CHECK(cu_clouds_bake_all(m, w, 60));
        for (int i = 0; i < 3; i++) frame(m, w);
        CHECK_EQ_INT(cu_clouds_incomplete(m), 0);
        n = cu_clouds_quads(m, &q);
        CHECK_EQ_INT(n, 2);
        const cu_cloud_quad *qa = quad_at(q, n, 0);
        qc = quad_at(q, n, xc);
        CHECK_MSG(qa && qc && qa->layers[0].id != 0 && qc->layers[0].id != 0, "pass %d", pass);
        if (qa && qc) {
            CHECK(qa->layers[0].id != qc->layers[0].id); /* no longer one set */
            if (pass == 1) CHECK(qa->layers[0].id != before); /* the original shows its edit */
            else CHECK(qc->layers[0].id != before);           /* the copy shows its own set */
        }
        cu_entity ec = entity_of(m, w, 1);
        CHECK(ec.id != 0 && cu_clouds_view_texture(m, ec, 0) != 0);
        cu_clouds_destroy(m);
        cu_world_destroy(w);
    }
    cu_scene_free(&s1);
    cu_scene_free(&s2);
    cu_scene_free(&s3);
    cu_jobs_shutdown();
}
