/* test_api.c — the public embedding API without GL (docs/embedding.md): world desc defaults, scene load
 * from memory and file with the error naming line and column, bakes and their events, cloud
 * handles (add / move / remove, stale handles), the blend weights the API reports, hot reload
 * (good and broken file), the headless bake through the disk cache, the log hook, and 1000
 * frames (run under ASan/LSan in the sanitizer build). Uses only <cumulus/cumulus.h> plus the
 * test harness. Clouds are tiny so every case bakes in well under a second.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "cumulus/cumulus.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"shadows\": \"off\","
    " \"bake\": {\"views\": %d, \"resolution\": 24, \"voxels\": 20, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [200, 1500, -100], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]},"
    "  {\"name\": \"b\", \"position\": [-900, 1300, 700], \"extinction\": 0.02,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [300, 200, 250], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

static char *scene_text(int views) {
    static char text[4096];
    snprintf(text, sizeof text, k_scene, views);
    return text;
}

static cumulus_world make_loaded(bool sync, int views) {
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 2, .sync_bake = sync});
    CHECK(cumulus_world_valid(w));
    const char *t = scene_text(views);
    cumulus_result r = cumulus_load_memory(w, t, strlen(t), "test");
    CHECK_MSG(r == CUMULUS_OK, "load: %s", cumulus_last_error(w));
    return w;
}

TEST(api, desc_defaults_resolved) {
    cumulus_world w = cumulus_world_make(NULL);
    CHECK(w.id != 0);
    cumulus_world_desc d = cumulus_query_world_desc(w);
    CHECK(d.threads >= 1);
    CHECK_EQ_INT(d.max_clouds, 4096);
    CHECK_EQ_INT(d.max_events, 1024);
    CHECK_EQ_INT(d.upload_budget_bytes, 16u << 20);
    CHECK(d.cache_dir && d.cache_dir[0]);
    CHECK(cumulus_version() == CUMULUS_VERSION_MAJOR * 10000 + CUMULUS_VERSION_MINOR * 100 + CUMULUS_VERSION_PATCH);
    cumulus_world_destroy(w);
    CHECK(!cumulus_world_valid(w));
    /* a stale handle is rejected everywhere, never dereferenced */
    CHECK(cumulus_update(w, 0.016, NULL) == CUMULUS_ERROR_INPUT);
    CHECK_EQ_INT(cumulus_query_cloud_count(w), 0);
    cumulus_world_destroy(w); /* twice: ignored */
    cumulus_world w2 = cumulus_world_make(NULL);
    CHECK(w2.id != w.id); /* the slot is reused with a new generation */
    CHECK(!cumulus_world_valid(w));
    cumulus_world_destroy(w2);
}

TEST(api, load_sync_bakes_and_events) {
    cumulus_world w = make_loaded(true, 4);
    CHECK_EQ_INT(cumulus_query_cloud_count(w), 2);
    CHECK_NEAR(cumulus_query_bake_progress(w), 1.0, 0);
    CHECK_EQ_INT(cumulus_query_bakes_pending(w), 0);
    CHECK(cumulus_update(w, 0.016, NULL) == CUMULUS_OK);
    int loaded = 0, done = 0;
    cumulus_event ev;
    while (cumulus_poll_event(w, &ev)) {
        if (ev.type == CUMULUS_EVENT_SCENE_LOADED) {
            loaded++;
            CHECK_EQ_INT(ev.scene_version, 1);
        }
        if (ev.type == CUMULUS_EVENT_BAKE_DONE) {
            done++;
            CHECK_EQ_INT(ev.views_total, 4);
            CHECK(cumulus_cloud_valid(w, ev.cloud));
        }
    }
    CHECK_EQ_INT(loaded, 1);
    CHECK_EQ_INT(done, 2);
    /* headless: no GPU textures (docs/embedding.md "GPU memory"); bad arguments are refused */
    cumulus_gpu_info g = {.bytes = 7, .textures = 7};
    CHECK(cumulus_query_gpu(w, &g));
    CHECK(g.bytes == 0 && g.full_bytes == 0 && g.peak_bytes == 0 && g.textures == 0);
    CHECK(!cumulus_query_gpu(w, NULL));
    cumulus_world_destroy(w);
    CHECK(!cumulus_query_gpu(w, &g));
}

TEST(api, async_bake_progress_events) {
    cumulus_world w = make_loaded(false, 8);
    int progress = 0, done = 0;
    double last = -1;
    for (int f = 0; f < 20000 && done < 2; f++) {
        cumulus_update(w, 0.001, &(cumulus_camera){.eye = {-3000, 50, 0}, .look = {0, 1500, 0}});
        double p = cumulus_query_bake_progress(w);
        CHECK(p >= last - 1e-12); /* monotone */
        last = p;
        cumulus_event ev;
        while (cumulus_poll_event(w, &ev)) {
            if (ev.type == CUMULUS_EVENT_BAKE_PROGRESS) {
                progress++;
                CHECK(ev.views_ready > 0 && ev.views_ready <= ev.views_total);
            }
            done += ev.type == CUMULUS_EVENT_BAKE_DONE;
            CHECK(ev.type != CUMULUS_EVENT_BAKE_FAILED);
        }
        struct timespec ts = {0, 1000000};
        nanosleep(&ts, NULL);
    }
    CHECK_EQ_INT(done, 2);
    CHECK(progress >= 1);
    CHECK_NEAR(cumulus_query_bake_progress(w), 1.0, 0);
    cumulus_world_destroy(w);
}

TEST(api, bad_scene_names_line_and_keeps_old) {
    cumulus_world w = make_loaded(true, 4);
    const char *bad = "{\"version\": 1,\n  \"clouds\": [ }";
    cumulus_result r = cumulus_load_memory(w, bad, strlen(bad), "bad.json");
    CHECK(r == CUMULUS_ERROR_INPUT);
    CHECK_MSG(strstr(cumulus_last_error(w), "bad.json:2:") != NULL, "error: %s", cumulus_last_error(w));
    CHECK_EQ_INT(cumulus_query_cloud_count(w), 2); /* the old scene stays */
    CHECK(cumulus_load_file(w, "/nonexistent/scene.json") != CUMULUS_OK);
    CHECK(strstr(cumulus_last_error(w), "/nonexistent/scene.json") != NULL);
    cumulus_world_destroy(w);
}

TEST(api, clouds_add_move_remove) {
    cumulus_world w = make_loaded(true, 4);
    /* at the template's height: it shares the template's baked views */
    cumulus_cloud c = cumulus_cloud_add(w, &(cumulus_cloud_desc){.template_name = "a", .position = {2000, 1500, 500}});
    CHECK(c.id != 0);
    CHECK_EQ_INT(cumulus_query_cloud_count(w), 3);
    CHECK(cumulus_cloud_add(w, &(cumulus_cloud_desc){.template_name = "nope"}).id == 0);
    CHECK(strstr(cumulus_last_error(w), "nope") != NULL);
    cumulus_update(w, 0.016, &(cumulus_camera){.eye = {2000, 0, 500}, .look = {2000, 1500, 500}});
    cumulus_cloud_info info;
    CHECK(cumulus_query_cloud(w, c, &info));
    CHECK_STR(info.name, "a");
    CHECK(info.state == CUMULUS_CLOUD_READY); /* it shares the template's views */
    CHECK_NEAR(info.position[0], 2000, 0);
    /* straight below: the under view takes all the weight (paper mode, e = 90°) */
    CHECK_NEAR(info.under_weight, 1.0, 1e-9);
    CHECK(cumulus_cloud_move(w, c, (double[3]){5000, 1500, 500}));
    cumulus_update(w, 0.016, &(cumulus_camera){.eye = {2000, 0, 500}, .look = {5000, 1500, 500}});
    CHECK(cumulus_query_cloud(w, c, &info));
    CHECK_NEAR(info.position[0], 5000, 0);
    CHECK_NEAR(info.r, 3000, 1e-6); /* distance in the ground plane from the moved centre */
    double sum = info.weight[0] + info.weight[1] + info.weight[2] + info.under_weight;
    CHECK_NEAR(sum, 1.0, 1e-9);
    CHECK(cumulus_cloud_remove(w, c));
    CHECK(!cumulus_cloud_valid(w, c));
    CHECK(!cumulus_cloud_move(w, c, (double[3]){0, 0, 0}));
    CHECK(!cumulus_query_cloud(w, c, &info));
    CHECK_EQ_INT(cumulus_query_cloud_count(w), 2);
    cumulus_cloud c2 = cumulus_cloud_add(w, &(cumulus_cloud_desc){.template_name = "b", .position = {0, 1400, 0}});
    CHECK(c2.id != c.id && !cumulus_cloud_valid(w, c)); /* same slot, new generation */
    cumulus_cloud all[8];
    CHECK_EQ_INT(cumulus_query_clouds(w, all, 8), 3);
    cumulus_world_destroy(w);
}

TEST(api, blend_at_baked_view_is_front_only) {
    cumulus_world w = make_loaded(true, 4);
    cumulus_cloud all[2];
    CHECK_EQ_INT(cumulus_query_clouds(w, all, 2), 2);
    cumulus_cloud_info info;
    CHECK(cumulus_query_cloud(w, all[0], &info));
    /* observer on ring view 1 (φ = 90°) of cloud "a" at the ground, looking horizontally at the
     * cloud's ground projection (e = 0: OB = 0 in paper mode): the front view alone. */
    double eye[3] = {info.position[0], 0, info.position[2] + 3000};
    cumulus_update(w, 0.016, &(cumulus_camera){.eye = {eye[0], eye[1], eye[2]}, .look = {info.position[0], 0, info.position[2]}});
    CHECK(cumulus_query_cloud(w, all[0], &info));
    CHECK_EQ_INT(info.view[0], 1);
    CHECK_NEAR(info.weight[0], 1.0, 1e-9);
    CHECK_NEAR(info.under_weight, 0.0, 1e-9);
    CHECK_NEAR(info.phi, 90.0, 1e-9);
    cumulus_world_destroy(w);
}

static void write_text(const char *path, const char *text) {
    FILE *f = fopen(path, "wb");
    CHECK(f != NULL);
    if (!f) return;
    fputs(text, f);
    fclose(f);
}

static void bump_mtime(const char *path, int seconds) {
    struct stat st;
    CHECK(stat(path, &st) == 0);
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "touch -d @%lld '%s'", (long long)st.st_mtim.tv_sec + seconds, path);
    CHECK(system(cmd) == 0);
}

TEST(api, hot_reload_good_and_broken) {
    char path[1024];
    snprintf(path, sizeof path, "%s/api_reload.json", cu_test_tmpdir());
    write_text(path, scene_text(4));
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 2, .sync_bake = true, .hot_reload = true});
    CHECK(cumulus_load_file(w, path) == CUMULUS_OK);
    cumulus_cloud keep = cumulus_cloud_add(w, &(cumulus_cloud_desc){.template_name = "b", .position = {0, 1400, 0}});
    cumulus_update(w, 0.0, NULL); /* the initial bakes' events */
    cumulus_event ev;
    while (cumulus_poll_event(w, &ev)) {}
    /* the file changes: cloud "a" moves */
    char text[4096];
    snprintf(text, sizeof text, "%s", scene_text(4));
    char *p = strstr(text, "[200, 1500, -100]");
    CHECK(p != NULL);
    if (p) memcpy(p, "[700, 1500, -100]", 17);
    write_text(path, text);
    bump_mtime(path, 5);
    cumulus_update(w, 1.0, NULL);
    int reloaded = 0, rebaked = 0;
    while (cumulus_poll_event(w, &ev)) {
        reloaded += ev.type == CUMULUS_EVENT_SCENE_LOADED && ev.scene_version == 2;
        rebaked += ev.type == CUMULUS_EVENT_BAKE_DONE || ev.type == CUMULUS_EVENT_BAKE_PROGRESS;
    }
    CHECK_EQ_INT(reloaded, 1);
    /* a horizontal move changes no bake hash: reloaded in place, nothing baked again */
    CHECK_EQ_INT(rebaked, 0);
    CHECK_EQ_INT(cumulus_query_bakes_pending(w), 0);
    CHECK(cumulus_cloud_valid(w, keep)); /* game clouds survive a reload */
    cumulus_cloud all[4];
    CHECK_EQ_INT(cumulus_query_clouds(w, all, 4), 3);
    cumulus_cloud_info info;
    CHECK(cumulus_query_cloud(w, all[0], &info));
    CHECK_NEAR(info.position[0], 700, 0);
    /* a broken save: RELOAD_FAILED, the last good scene stays */
    write_text(path, "{\"version\": 1, \"clouds\": [");
    bump_mtime(path, 10);
    cumulus_update(w, 1.0, NULL);
    int failed = 0;
    while (cumulus_poll_event(w, &ev)) {
        if (ev.type == CUMULUS_EVENT_RELOAD_FAILED) {
            failed++;
            CHECK(strstr(ev.message, "api_reload.json") != NULL);
        }
    }
    CHECK_EQ_INT(failed, 1);
    CHECK_EQ_INT(cumulus_query_cloud_count(w), 3);
    cumulus_world_destroy(w);
}

TEST(api, headless_bake_through_cache) {
    char cache[1024];
    cu_test_scratch(cache, sizeof cache, "api_cache");
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 2, .cache_dir = cache});
    const char *t = scene_text(4);
    CHECK(cumulus_load_memory(w, t, strlen(t), "test") == CUMULUS_OK);
    cumulus_bake_result r;
    CHECK_MSG(cumulus_bake(w, NULL, &r) == CUMULUS_OK, "bake: %s", cumulus_last_error(w));
    CHECK_EQ_INT(r.clouds, 2);
    CHECK(r.cache_misses > 0);
    CHECK(strncmp(r.out_dir, cache, strlen(cache)) == 0);
    char manifest[1200];
    snprintf(manifest, sizeof manifest, "%s/manifest.json", r.out_dir);
    struct stat st;
    CHECK(stat(manifest, &st) == 0);
    cumulus_update(w, 0.016, NULL); /* the baked views are used: nothing pending */
    CHECK_EQ_INT(cumulus_query_bakes_pending(w), 0);
    CHECK_NEAR(cumulus_query_bake_progress(w), 1.0, 0);
    cumulus_bake_result r2;
    CHECK(cumulus_bake(w, NULL, &r2) == CUMULUS_OK);
    CHECK_EQ_INT(r2.cache_misses, 0);
    CHECK(r2.cache_hits > 0);
    cumulus_world_destroy(w);
}

/* A load that rebuilds the clouds (a scene with other clouds) takes the unchanged ones from the
 * folder of the last cumulus_bake; without .sync_bake their files load on the workers: the call
 * returns before any view is stored, and the views arrive in cumulus_update (docs/embedding.md
 * "Threading", docs/sky_scale.md §3). */
TEST(api, rebuild_loads_the_bake_folder_in_the_background) {
    char cache[1024];
    cu_test_scratch(cache, sizeof cache, "api_cache_async");
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 2, .cache_dir = cache});
    const char *t = scene_text(4);
    CHECK(cumulus_load_memory(w, t, strlen(t), "test") == CUMULUS_OK);
    cumulus_bake_result r;
    CHECK_MSG(cumulus_bake(w, NULL, &r) == CUMULUS_OK, "bake: %s", cumulus_last_error(w));
    for (int i = 0; i < 20000 && cumulus_query_bakes_pending(w) > 0; i++) cumulus_update(w, 0.016, NULL);
    CHECK_EQ_INT(cumulus_query_bakes_pending(w), 0);
    /* the same two clouds and a third: another cloud list, so the runtime is made again */
    char text[5000];
    snprintf(text, sizeof text, "%s", t);
    char *end = strstr(text, "}]}],");
    CHECK(end != NULL);
    if (!end) {
        cumulus_world_destroy(w);
        return;
    }
    const char *third = ", {\"name\": \"c\", \"position\": [900, 1400, 600], \"extinction\": 0.01,"
                        " \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [250, 200, 250], \"density_center\": 1,"
                        " \"density_surface\": 0.2}]}],";
    char tail[4096];
    snprintf(tail, sizeof tail, "%s", end + strlen("}]}],"));
    snprintf(end, sizeof text - (size_t)(end - text), "}]}%s%s", third, tail);
    cumulus_event ev;
    while (cumulus_poll_event(w, &ev)) {}
    CHECK_MSG(cumulus_load_memory(w, text, strlen(text), "test3") == CUMULUS_OK, "load: %s", cumulus_last_error(w));
    /* nothing stored yet: a and b wait for their files as c for its bake (a load on the calling
     * thread would have left only c pending) */
    CHECK_EQ_INT(cumulus_query_bakes_pending(w), 3);
    cumulus_cloud cl[3];
    CHECK_EQ_INT(cumulus_query_clouds(w, cl, 3), 3);
    cumulus_cloud_info info;
    int done = 0;
    for (int i = 0; i < 20000 && cumulus_query_bakes_pending(w) > 0; i++) {
        cumulus_update(w, 0.016, NULL);
        while (cumulus_poll_event(w, &ev)) done += ev.type == CUMULUS_EVENT_BAKE_DONE;
        struct timespec ts = {0, 1000000};
        nanosleep(&ts, NULL);
    }
    CHECK_EQ_INT(cumulus_query_bakes_pending(w), 0);
    cumulus_update(w, 0.016, NULL); /* the clouds' states follow the views delivered in the last one */
    while (cumulus_poll_event(w, &ev)) done += ev.type == CUMULUS_EVENT_BAKE_DONE;
    CHECK_EQ_INT(done, 3);
    for (int i = 0; i < 3; i++) {
        CHECK(cumulus_query_cloud(w, cl[i], &info));
        CHECK_MSG(info.state == CUMULUS_CLOUD_READY && info.views_ready == 4, "cloud %s: state %d, %d views", info.name,
                  info.state, info.views_ready);
    }
    cumulus_world_destroy(w);
}

typedef struct log_capture {
    int api_warnings;
    char last[512];
} log_capture;

static void capture(cumulus_log_level level, const char *tag, const char *msg, void *user) {
    log_capture *c = user;
    if (level == CUMULUS_LOG_WARN && strcmp(tag, "API") == 0) {
        c->api_warnings++;
        snprintf(c->last, sizeof c->last, "%s", msg);
    }
}

TEST(api, log_hook_gets_tagged_messages) {
    log_capture c = {0};
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 1, .log = capture, .log_user = &c,
                                                               .log_level = CUMULUS_LOG_WARN});
    CHECK(cumulus_cloud_add(w, &(cumulus_cloud_desc){.template_name = "a"}).id == 0);
    CHECK_EQ_INT(c.api_warnings, 1);
    CHECK_STR(c.last, "cumulus_cloud_add: no scene loaded");
    CHECK_STR(cumulus_last_error(w), "API: cumulus_cloud_add: no scene loaded");
    cumulus_world_destroy(w);
}

static int g_allocs, g_frees;
static void *my_alloc(size_t n, void *u) {
    (void)u;
    g_allocs++;
    return malloc(n);
}
static void my_free(void *p, void *u) {
    (void)u;
    g_frees++;
    free(p);
}

TEST(api, allocator_hook_balanced) {
    g_allocs = g_frees = 0;
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 1, .allocator = {.alloc = my_alloc, .free = my_free}});
    CHECK(w.id != 0);
    CHECK(g_allocs >= 4);
    cumulus_world_destroy(w);
    CHECK_EQ_INT(g_allocs, g_frees);
    CHECK(cumulus_world_make(&(cumulus_world_desc){.allocator = {.alloc = my_alloc}}).id == 0); /* free missing */
}

TEST(api, frames_1000) {
    cumulus_world w = make_loaded(false, 4);
    cumulus_cloud extra = {0};
    for (int f = 0; f < 1000; f++) {
        double t = f * 0.016;
        cumulus_camera cam = {.eye = {3000 * cos(t), 50 + 10 * f % 700, 3000 * sin(t)}, .look = {0, 1500, 0},
                              .fov = 60, .aspect = 16.0 / 9.0};
        CHECK(cumulus_update(w, 0.016, &cam) == CUMULUS_OK);
        if (f == 100) extra = cumulus_cloud_add(w, &(cumulus_cloud_desc){.template_name = "a", .position = {100, 1700, 100}});
        if (f > 100 && f < 900) cumulus_cloud_move(w, extra, (double[3]){100 + f, 1700, 100});
        if (f == 900) CHECK(cumulus_cloud_remove(w, extra));
        if (f == 500) CHECK(cumulus_set_sun(w, (double[3]){0.2, 0.9, 0.1}, NULL));
        cumulus_event ev;
        while (cumulus_poll_event(w, &ev)) CHECK(ev.type != CUMULUS_EVENT_BAKE_FAILED);
    }
    CHECK_EQ_INT(cumulus_query_cloud_count(w), 2);
    cumulus_world_destroy(w);
}

static void set_extinctions(char *text, const char *e1, const char *e2) {
    char *p = strstr(text, "\"extinction\": 0.01");
    CHECK(p != NULL);
    if (p) memcpy(p + 14, e1, 4);
    p = strstr(text, "\"extinction\": 0.02");
    CHECK(p != NULL);
    if (p) memcpy(p + 14, e2, 4);
}

TEST(api, bake_cache_stays_within_budget) {
    char cache[1024];
    cu_test_scratch(cache, sizeof cache, "api_cache_budget");
    const char *a = scene_text(4);
    char b[4096];
    snprintf(b, sizeof b, "%s", a);
    set_extinctions(b, "0.03", "0.04"); /* other clouds: other hashes */
    /* scene A alone: its size */
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 2, .cache_dir = cache});
    CHECK(cumulus_load_memory(w, a, strlen(a), "a") == CUMULUS_OK);
    cumulus_bake_result r;
    CHECK(cumulus_bake(w, NULL, &r) == CUMULUS_OK);
    CHECK_EQ_INT(r.cache_trimmed, 0);
    uint64_t size_a = r.cache_bytes;
    CHECK(size_a > 0);
    cumulus_world_destroy(w);
    /* a budget of 1.5 × A: baking B must evict (some of) A, and keep B */
    size_t budget = (size_t)(size_a * 3 / 2);
    w = cumulus_world_make(&(cumulus_world_desc){.threads = 2, .cache_dir = cache, .cache_budget_bytes = budget});
    CHECK(cumulus_load_memory(w, b, strlen(b), "b") == CUMULUS_OK);
    CHECK(cumulus_bake(w, NULL, &r) == CUMULUS_OK);
    CHECK_EQ_INT(r.cache_misses, 2);
    CHECK(r.cache_trimmed >= 1);
    CHECK_MSG(r.cache_bytes <= budget, "%llu > %zu", (unsigned long long)r.cache_bytes, budget);
    CHECK(cumulus_bake(w, NULL, &r) == CUMULUS_OK); /* B is the most recent: still there */
    CHECK_EQ_INT(r.cache_hits, 2);
    CHECK_EQ_INT(r.cache_trimmed, 0);
    CHECK(cumulus_load_memory(w, a, strlen(a), "a") == CUMULUS_OK);
    CHECK(cumulus_bake(w, NULL, &r) == CUMULUS_OK); /* A was (partly) evicted */
    CHECK(r.cache_misses >= 1);
    CHECK(r.cache_bytes <= budget);
    cumulus_world_destroy(w);
}

TEST(api, add_at_other_height_bakes_in_background) {
    cumulus_world w = make_loaded(true, 4);
    cumulus_cloud c = cumulus_cloud_add(w, &(cumulus_cloud_desc){.template_name = "a", .position = {2000, 1900, 500}});
    CHECK(c.id != 0);
    int done = 0;
    cumulus_cloud_info info = {0};
    for (int f = 0; f < 20000 && !done; f++) {
        cumulus_update(w, 0.001, &(cumulus_camera){.eye = {-3000, 50, 0}, .look = {0, 1500, 0}});
        cumulus_event ev;
        while (cumulus_poll_event(w, &ev)) done |= ev.type == CUMULUS_EVENT_BAKE_DONE && ev.cloud.id == c.id;
        struct timespec ts = {0, 1000000};
        if (!done) nanosleep(&ts, NULL);
    }
    CHECK(done);
    CHECK(cumulus_query_cloud(w, c, &info));
    CHECK(info.state == CUMULUS_CLOUD_READY);
    CHECK_NEAR(info.position[1], 1900, 0);
    cumulus_cloud all[3];
    CHECK_EQ_INT(cumulus_query_clouds(w, all, 3), 3);
    for (int i = 0; i < 3; i++) {
        CHECK(cumulus_query_cloud(w, all[i], &info));
        CHECK_MSG(info.state == CUMULUS_CLOUD_READY, "cloud %d state %d", i, (int)info.state);
    }
    cumulus_world_destroy(w);
}

/* cumulus_sun_at (docs/time_of_day.md): NOAA's solar position through the public header. At 0° on
 * the March equinox (day 80) at true solar noon (12:00 minus the equation of time, −7.6 min) the sun
 * is within 1° of the zenith; at 51.48 N on June 21 at noon it is 61.96° up (90 − 51.48 + 23.44) in
 * the south (+z); at midnight it is below the horizon (y < 0); bad arguments leave out untouched. */
TEST(api, sun_at_time_of_day) {
    double d[3];
    CHECK(cumulus_sun_at(12.0 + 7.6 / 60.0, 0.0, 80, d));
    CHECK_MSG(d[1] > cos(1.0 * 3.14159265358979 / 180), "equinox noon sun y = %g", d[1]);
    CHECK(cumulus_sun_at(12.0, 51.48, 172, d));
    CHECK_NEAR(asin(d[1]) * 180 / 3.14159265358979, 61.96, 0.15);
    CHECK(d[2] > 0.4);
    CHECK_NEAR(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], 1.0, 1e-12);
    CHECK(cumulus_sun_at(0.0, 51.48, 172, d));
    CHECK(d[1] < 0 && isfinite(d[0]) && isfinite(d[2]));
    double keep[3] = {7, 8, 9};
    CHECK(!cumulus_sun_at(25, 0, 1, keep));
    CHECK(!cumulus_sun_at(12, 91, 1, keep));
    CHECK(!cumulus_sun_at(12, 0, 0, keep));
    CHECK(!cumulus_sun_at(NAN, 0, 1, keep));
    CHECK(!cumulus_sun_at(12, 0, 1, NULL));
    CHECK(keep[0] == 7 && keep[1] == 8 && keep[2] == 9);
    /* the result is a sun cumulus_set_sun takes */
    cumulus_world w = make_loaded(true, 4);
    CHECK(cumulus_sun_at(9.0, 45.0, 172, d));
    CHECK(cumulus_set_sun(w, d, NULL));
    cumulus_world_destroy(w);
}

/* A tint or a dimmer sun through cumulus_set_sun (same direction) bakes nothing: the baked views are
 * per unit I0 (docs/time_of_day.md "Colour and intensity"), so no bake is pending and no bake event
 * comes in the frames after it, while the new irradiance is the scene's. */
/* docs/time_of_day.md §7: in a scene whose bake splits the ambient light, a new sky and ground
 * radiance bakes nothing (no pending bake, no bake event); a mixed scene refuses the call. */
TEST(api, ambient_change_bakes_nothing_in_a_split_scene) {
    char text[4096];
    const char *base = scene_text(4), *at = strstr(base, "[0.4, 0.8, 0.2]}");
    CHECK(at != NULL);
    if (!at) return;
    snprintf(text, sizeof text, "%.*s[0.4, 0.8, 0.2], \"ambient\": [0.04, 0.02], \"ambient_layout\": \"split\"}%s",
             (int)(at - base), base, at + strlen("[0.4, 0.8, 0.2]}"));
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 2, .sync_bake = true});
    CHECK_MSG(cumulus_load_memory(w, text, strlen(text), "split") == CUMULUS_OK, "load: %s", cumulus_last_error(w));
    cumulus_update(w, 0.016, NULL);
    CHECK_EQ_INT(cumulus_query_bakes_pending(w), 0);
    cumulus_event ev;
    while (cumulus_poll_event(w, &ev)) {}
    const double skies[3][3] = {{0.01, 0.01, 0.02}, {0.3, 0.2, 0.1}, {0, 0, 0}}, ground[3] = {0.05, 0.04, 0.03};
    int pending = 0, bake_events = 0;
    for (int k = 0; k < 3; k++) {
        CHECK(cumulus_set_ambient(w, skies[k], k == 1 ? ground : NULL));
        for (int i = 0; i < 10; i++) {
            CHECK(cumulus_update(w, 0.016, NULL) == CUMULUS_OK);
            pending += cumulus_query_bakes_pending(w);
            while (cumulus_poll_event(w, &ev))
                bake_events += ev.type == CUMULUS_EVENT_BAKE_PROGRESS || ev.type == CUMULUS_EVENT_BAKE_DONE ||
                               ev.type == CUMULUS_EVENT_BAKE_FAILED;
        }
    }
    CHECK(cumulus_set_ambient(w, NULL, NULL));
    CHECK_EQ_INT(pending, 0);
    CHECK_EQ_INT(bake_events, 0);
    cumulus_world_destroy(w);
    cumulus_world m = make_loaded(true, 4); /* mixed: the ambient light is baked in */
    CHECK(!cumulus_set_ambient(m, skies[0], ground));
    cumulus_world_destroy(m);
}

TEST(api, tint_change_bakes_nothing) {
    cumulus_world w = make_loaded(false, 4);
    for (int i = 0; i < 2000 && cumulus_query_bakes_pending(w) > 0; i++) {
        cumulus_update(w, 0.016, NULL);
        struct timespec ts = {0, 2000000};
        nanosleep(&ts, NULL);
    }
    CHECK_EQ_INT(cumulus_query_bakes_pending(w), 0);
    cumulus_update(w, 0.016, NULL);
    cumulus_event ev;
    while (cumulus_poll_event(w, &ev)) {}
    const double dir[3] = {0.4, 0.8, 0.2}, sunset[3] = {1.0, 0.45, 0.15}, dim[3] = {0.2, 0.2, 0.2};
    int pending = 0, bake_events = 0;
    for (int k = 0; k < 2; k++) {
        CHECK(cumulus_set_sun(w, dir, k == 0 ? sunset : dim));
        for (int i = 0; i < 20; i++) {
            CHECK(cumulus_update(w, 0.016, NULL) == CUMULUS_OK);
            pending += cumulus_query_bakes_pending(w);
            while (cumulus_poll_event(w, &ev))
                bake_events += ev.type == CUMULUS_EVENT_BAKE_PROGRESS || ev.type == CUMULUS_EVENT_BAKE_DONE ||
                               ev.type == CUMULUS_EVENT_BAKE_FAILED;
        }
    }
    CHECK_EQ_INT(pending, 0);
    CHECK_EQ_INT(bake_events, 0);
    CHECK_NEAR(cumulus_query_bake_progress(w), 1.0, 0);
    cumulus_world_destroy(w);
}
