/* test_bake_plan.c — the bake following a plan (bake_plan.h): cu_bake_desc.select and
 * cu_bake_scene_planned. A `shadows: off` scene makes no transmittance map (counted in the report,
 * no file on disk, null in the manifest); a terrain-only scene does no bake work at all; a plan
 * that drops under views writes "under": null and no under.png; the selection is in the hash.
 * Small bakes (views 8, resolution 32, voxels 24) keep it quick on two shared cores. */
#include <cjson/cJSON.h>
#include <stdlib.h>
#include <string.h>

#include "plan/bake_plan.h"
#include "core/util.h"
#include "tests/test.h"

static cu_scene load(const char *name) {
    cu_scene s;
    cu_error err = {0};
    char p[1024];
    snprintf(p, sizeof p, "%s/assets/scenes/%s", CUMULUS_SOURCE_DIR, name);
    cu_status st = cu_scene_load_file(&s, p, &err);
    CHECK_MSG(st == 0, "%s: %s", name, err.msg);
    return s;
}

static char *dir_for(const char *name) {
    static char buf[8][512];
    static int k;
    char *p = buf[k++ & 7];
    snprintf(p, 512, "%s/%s", cu_test_tmpdir(), name);
    return p;
}

static cu_bake_desc small(const cu_scene *s, const char *out) {
    return (cu_bake_desc){.scene = s, .out_dir = out, .threads = 2, .views = 8, .resolution = 32, .voxels = 24, .orders = 2};
}

static cJSON *manifest(const char *dir) {
    char p[1024];
    snprintf(p, sizeof p, "%s/manifest.json", dir);
    size_t n = 0;
    char *t = cu_read_file(p, &n, 0, NULL);
    CHECK_MSG(t != NULL, "%s missing", p);
    cJSON *j = cJSON_ParseWithLength(t, n);
    free(t);
    CHECK(j != NULL);
    return j;
}

static bool exists(const char *dir, const char *folder, const char *file) {
    char p[1024];
    snprintf(p, sizeof p, "%s/%s/%s", dir, folder, file);
    return cu_file_exists(p);
}

/* The folder a manifest cloud's files would be in: cloud_<i>_<name>. */
static void folder_of(int i, const char *name, char *dst, size_t cap) { snprintf(dst, cap, "cloud_%d_%s", i, name); }

TEST(bake_plan, shadows_off_makes_no_transmittance_maps) {
    cu_scene s = load("shadows_off.json");
    const char *out = dir_for("shadows_off");
    cu_bake_desc d = small(&s, out);
    cu_bake_report r;
    cu_plan p;
    cu_error err = {0};
    CHECK_MSG(cu_bake_scene_planned(&d, NULL, &p, &r, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(s.cloud_count, 3);
    CHECK_EQ_INT(r.transmittance_maps, 0);
    CHECK_EQ_INT(p.transmittance_maps, 0);
    CHECK_EQ_INT(r.ring_views, p.ring_views);
    CHECK_EQ_INT(r.under_views, p.under_views);
    CHECK(r.ring_views > 0);
    CHECK_EQ_INT(r.images, r.ring_views + r.under_views);
    CHECK_EQ_INT(r.t.images, r.images); /* every image was cast (no cache) */
    cJSON *m = manifest(out);
    const cJSON *clouds = cJSON_GetObjectItemCaseSensitive(m, "clouds");
    CHECK_EQ_INT(cJSON_GetArraySize(clouds), 3);
    int i = 0;
    const cJSON *c;
    cJSON_ArrayForEach(c, clouds) {
        const cJSON *t = cJSON_GetObjectItemCaseSensitive(c, "transmittance");
        CHECK_MSG(t && cJSON_IsNull(t), "cloud %d: transmittance is not null", i);
        char f[128];
        folder_of(i, s.clouds[i].name, f, sizeof f);
        CHECK_MSG(!exists(out, f, "transmittance.png"), "%s/transmittance.png was written", f);
        if (cu_plan_products(&p, i) & CU_PLAN_RING) CHECK(exists(out, f, "view_000.png"));
        i++;
    }
    cJSON_Delete(m);
    /* the same scene without the plan: a transmittance map per cloud (the counter can fail) */
    cu_bake_report full;
    CHECK_EQ_INT(cu_bake_scene(&d, &full, &err), 0);
    CHECK_EQ_INT(full.transmittance_maps, 3);
    CHECK(exists(out, "cloud_0_castle", "transmittance.png"));
    /* baking with the plan again into the same folder removes the left-over maps */
    CHECK_EQ_INT(cu_bake_scene_planned(&d, NULL, NULL, &r, &err), 0);
    CHECK(!exists(out, "cloud_0_castle", "transmittance.png"));
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(bake_plan, terrain_only_does_no_bake_work) {
    cu_scene s = load("terrain_only.json");
    const char *out = dir_for("terrain_only"), *cache = dir_for("terrain_only_cache");
    cu_bake_desc d = small(&s, out);
    d.cache_dir = cache;
    cu_bake_report r;
    cu_error err = {0};
    CHECK_MSG(cu_bake_scene_planned(&d, NULL, NULL, &r, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(r.images, 0);
    CHECK_EQ_INT(r.t.images, 0);
    CHECK(r.t.samples == 0);
    CHECK_EQ_INT(r.t.ellipsoids, 0);
    CHECK_EQ_INT(r.ring_views + r.under_views + r.transmittance_maps, 0);
    CHECK_EQ_INT(r.cache_hits + r.cache_misses, 0);
    cJSON *m = manifest(out);
    CHECK_EQ_INT(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(m, "clouds")), 0);
    cJSON_Delete(m);
    cu_scene_free(&s);
}

TEST(bake_plan, pruned_under_views_are_null_in_the_manifest) {
    cu_scene s = load("plan_low.json"); /* camera bounds below the clouds, calibrated under mode */
    const char *out = dir_for("plan_low");
    cu_bake_desc d = small(&s, out);
    cu_bake_report r;
    cu_plan p;
    cu_error err = {0};
    CHECK_MSG(cu_bake_scene_planned(&d, NULL, &p, &r, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(p.under_views, 0);
    CHECK_EQ_INT(r.under_views, 0);
    CHECK_EQ_INT(r.ring_views, 2 * 8);
    cJSON *m = manifest(out);
    const cJSON *c;
    int i = 0;
    cJSON_ArrayForEach(c, cJSON_GetObjectItemCaseSensitive(m, "clouds")) {
        const cJSON *u = cJSON_GetObjectItemCaseSensitive(c, "under");
        CHECK_MSG(u && cJSON_IsNull(u), "cloud %d: under is not null", i);
        CHECK_EQ_INT(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(c, "views")), 8);
        CHECK(cJSON_IsNumber(cJSON_GetObjectItemCaseSensitive(c, "hash")) == 0); /* a string, as before */
        char f[128];
        folder_of(i, s.clouds[i].name, f, sizeof f);
        CHECK(!exists(out, f, "under.png") && exists(out, f, "view_007.png"));
        /* the planned resolution is what the file holds */
        char path[1024];
        snprintf(path, sizeof path, "%s/%s/view_003.png", out, f);
        cu_image img = {0};
        CHECK_EQ_INT(cu_image_read_png(&img, path, NULL), 0);
        CHECK_EQ_INT(img.width, p.clouds[i].resolution);
        CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(c, "resolution")->valuedouble, p.clouds[i].resolution);
        cu_image_free(&img);
        i++;
    }
    CHECK_EQ_INT(i, 2);
    cJSON_Delete(m);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(bake_plan, selection_is_part_of_the_hash_and_the_cache_key) {
    cu_scene s = load("plan_low.json");
    cu_bake_settings st = cu_scene_cloud_bake(&s, 0);
    uint64_t h = cu_bake_hash(&s.clouds[0], &st, &s.sun);
    cu_bake_select all = {CU_BAKE_ALL, st.resolution, st.resolution, 0, 0};
    CHECK(cu_bake_hash_select(&s.clouds[0], &st, &s.sun, &all) == h); /* old caches stay valid */
    CHECK(cu_bake_hash_select(&s.clouds[0], &st, &s.sun, NULL) == h);
    cu_bake_select ring = {CU_BAKE_RING, st.resolution, st.resolution, 0, 0};
    uint64_t hr = cu_bake_hash_select(&s.clouds[0], &st, &s.sun, &ring);
    CHECK(hr != h);
    ring.resolution = st.resolution / 2;
    uint64_t hr2 = cu_bake_hash_select(&s.clouds[0], &st, &s.sun, &ring);
    CHECK(hr2 != hr && hr2 != h);
    all.trans_resolution = st.resolution / 2;
    CHECK(cu_bake_hash_select(&s.clouds[0], &st, &s.sun, &all) != h);
    /* a pruned bake into a cache, then the full one: a miss (never the pruned entry), then hits */
    const char *cache = dir_for("sel_cache");
    cu_bake_desc d = small(&s, dir_for("sel_out"));
    d.cache_dir = cache;
    cu_bake_report r;
    cu_error err = {0};
    CHECK_EQ_INT(cu_bake_scene_planned(&d, NULL, NULL, &r, &err), 0);
    CHECK_EQ_INT(r.cache_misses, 2);
    CHECK_EQ_INT(cu_bake_scene_planned(&d, NULL, NULL, &r, &err), 0);
    CHECK_EQ_INT(r.cache_hits, 2);
    CHECK_EQ_INT(r.t.images, 0);
    CHECK_EQ_INT(cu_bake_scene(&d, &r, &err), 0);
    CHECK_EQ_INT(r.cache_misses, 2);
    CHECK_EQ_INT(r.under_views, 2);
    CHECK_EQ_INT(r.transmittance_maps, 2);
    cu_scene_free(&s);
}
