/* test_bake.c — the bake of paper §6.1 (docs/contract.md §4, §6): view geometry, yaw, manifest shape, hash,
 * thread independence of every byte, cache hit/miss, sun below the horizon, ω = 0. Small grids
 * and images keep it to seconds. */
#include <cjson/cJSON.h>
#include <stdlib.h>
#include <string.h>

#include "assets/disk_cache.h"
#include "cloud_bake/bake.h"
#include "core/util.h"
#include "tests/test.h"

/* A small two-ellipsoid scene with fast settings. The scene owns nothing (do not cu_scene_free). */
typedef struct fixture {
    cu_scene scene;
    cu_cloud_desc cloud[2];
    cu_ellipsoid ell[2];
} fixture;

static void make_fixture(fixture *f) {
    memset(f, 0, sizeof *f);
    cu_scene_defaults(&f->scene);
    f->scene.bake.views = 4;
    f->scene.bake.resolution = 24;
    f->scene.bake.voxels = 20;
    f->scene.bake.orders = 2;
    f->scene.bake.pattern_radius = 2;
    f->ell[0] = (cu_ellipsoid){{0, 0, 0}, {400, 250, 300}, 1.0, 0.2};
    f->ell[1] = (cu_ellipsoid){{250, 120, 0}, {200, 150, 180}, 0.8, 0.3};
    cu_cloud_desc *c = &f->cloud[0];
    strcpy(c->name, "one");
    c->position[0] = 100;
    c->position[1] = 1500;
    c->position[2] = -200;
    c->extinction = 0.01;
    c->albedo = 1;
    c->ellipsoids = f->ell;
    c->ellipsoid_count = 2;
    f->scene.clouds = f->cloud;
    f->scene.cloud_count = 1;
}

static char *dir_for(const char *name) {
    static char buf[8][512];
    static int k;
    char *p = buf[k++ & 7];
    snprintf(p, 512, "%s/%s", cu_test_tmpdir(), name);
    return p;
}

static cu_status bake(fixture *f, const char *out, int threads, bool flt, const char *cache, cu_bake_report *r) {
    cu_bake_desc d = {.scene = &f->scene, .out_dir = out, .threads = threads, .write_float = flt, .cache_dir = cache};
    cu_error err = {0};
    cu_status st = cu_bake_scene(&d, r, &err);
    if (st) fprintf(stderr, "bake: %s\n", err.msg);
    return st;
}

static char *slurp(const char *dir, const char *name, size_t *n) {
    char p[1024];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    return cu_read_file(p, n, 0, NULL);
}

static const char *FILES[] = {"cloud_0_one/view_000.png", "cloud_0_one/view_001.png", "cloud_0_one/view_002.png",
                              "cloud_0_one/view_003.png", "cloud_0_one/under.png", "cloud_0_one/transmittance.png",
                              "cloud_0_one/view_002.pfm", "cloud_0_one/view_002_alpha.pfm",
                              "cloud_0_one/under.pfm", "cloud_0_one/transmittance_alpha.pfm", "manifest.json"};
#define NFILES ((int)(sizeof FILES / sizeof FILES[0]))

TEST(bake, ring_views_cover_the_bounding_square) {
    fixture f;
    make_fixture(&f);
    cu_bake_settings s = cu_scene_cloud_bake(&f.scene, 0);
    double R = cu_cloud_bounding_radius(&f.cloud[0]);
    for (int i = 0; i < 4; i++) {
        cu_bake_view v;
        CHECK_EQ_INT(cu_bake_ring_view(&f.cloud[0], R, &s, i, &v, NULL), 0);
        CHECK_NEAR(v.phi, 90.0 * i, 1e-12);
        CHECK_NEAR(v.eye.y, 0, 1e-12);
        double dx = v.eye.x - 100, dz = v.eye.z + 200;
        CHECK_NEAR(sqrt(dx * dx + dz * dz), 3000, 1e-9);
        CHECK_NEAR(atan2(dz, dx) / CU_DEG + (i > 2 ? 360 : 0), 90.0 * i, 1e-9);
        /* the ray through the middle of the top edge meets the plane through the centre at R */
        const cu_camera *cam = &v.camera;
        cu_v3 d = cu_camera_ray(cam, cam->width * 0.5, 0);
        double t = -cu_v3_dot(cam->eye, cam->fwd) / cu_v3_dot(d, cam->fwd);
        cu_v3 hit = cu_v3_add(cam->eye, cu_v3_scale(d, t));
        CHECK_NEAR(cu_v3_len(hit), R, 1e-6 * R);
        CHECK(cu_v3_dot(hit, cu_v3_make(0, 1, 0)) > 0); /* the top of the image is up */
        /* the centre ray passes through the cloud centre */
        cu_v3 c = cu_camera_ray(cam, cam->width * 0.5, cam->height * 0.5);
        CHECK_NEAR(cu_v3_len(cu_v3_cross(c, cam->eye)), 0, 1e-6 * cu_v3_len(cam->eye));
    }
    cu_bake_view u;
    CHECK_EQ_INT(cu_bake_under_view(&f.cloud[0], R, 24, &u, NULL), 0);
    CHECK_NEAR(u.camera.fwd.y, 1, 1e-12);
    CHECK_NEAR(u.camera.up.z, 1, 1e-12); /* image up = +z */
    f.cloud[0].position[1] = 0;
    cu_error err = {0};
    CHECK_EQ_INT(cu_bake_under_view(&f.cloud[0], R, 24, &u, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "one") != NULL);
}

/* A yawed cloud under a sun yawed with it, seen from a ring position yawed with it, is the same
 * object-space picture: view k+1 of the yawed cloud equals view k of the plain one. */
TEST(bake, yaw_rotates_observers_and_sun_into_object_space) {
    fixture f;
    make_fixture(&f);
    f.scene.sun.direction[0] = 0.6;
    f.scene.sun.direction[1] = 0.6;
    f.scene.sun.direction[2] = 0.52915;
    cu_bake_settings s = cu_scene_cloud_bake(&f.scene, 0);
    cu_cloud_volume a, b;
    CHECK_EQ_INT(cu_cloud_volume_load(&a, &f.cloud[0], &s, &f.scene.sun, 2, false, NULL, NULL), 0);
    cu_cloud_desc yawed = f.cloud[0];
    yawed.yaw = 90;
    cu_sun sun2 = f.scene.sun;
    cu_v3 l = cu_yaw_to_world(cu_v3_from(f.scene.sun.direction), 90);
    sun2.direction[0] = l.x;
    sun2.direction[1] = l.y;
    sun2.direction[2] = l.z;
    CHECK_EQ_INT(cu_cloud_volume_load(&b, &yawed, &s, &sun2, 2, false, NULL, NULL), 0);
    CHECK_NEAR(a.sun_object.x, b.sun_object.x, 1e-12);
    CHECK_NEAR(a.sun_object.z, b.sun_object.z, 1e-12);
    cu_bake_view va, vb;
    CHECK_EQ_INT(cu_bake_ring_view(&f.cloud[0], a.radius, &s, 0, &va, NULL), 0);
    CHECK_EQ_INT(cu_bake_ring_view(&yawed, b.radius, &s, 1, &vb, NULL), 0);
    cu_image ia, ib;
    CHECK_EQ_INT(cu_volume_render(&a.volume, &va.camera, a.irradiance, 1, &ia, NULL, NULL), 0);
    CHECK_EQ_INT(cu_volume_render(&b.volume, &vb.camera, b.irradiance, 1, &ib, NULL, NULL), 0);
    double maxd = 0, sum = 0;
    for (int i = 0; i < 24 * 24 * 4; i++) {
        double dd = fabs(ia.rgba[i] - ib.rgba[i]);
        if (dd > maxd) maxd = dd;
        sum += ia.rgba[i];
    }
    CHECK(sum > 1);
    CHECK_MSG(maxd < 1e-4, "yawed view differs by %g", maxd);
    /* and a different view of the plain cloud does differ (the test can fail) */
    CHECK_EQ_INT(cu_bake_ring_view(&f.cloud[0], a.radius, &s, 1, &va, NULL), 0);
    cu_image_free(&ia);
    CHECK_EQ_INT(cu_volume_render(&a.volume, &va.camera, a.irradiance, 1, &ia, NULL, NULL), 0);
    maxd = 0;
    for (int i = 0; i < 24 * 24 * 4; i++) maxd = fmax(maxd, fabs(ia.rgba[i] - ib.rgba[i]));
    CHECK(maxd > 1e-3);
    cu_image_free(&ia);
    cu_image_free(&ib);
    cu_cloud_volume_unload(&a);
    cu_cloud_volume_unload(&b);
}

TEST(bake, manifest_shape_and_files) {
    fixture f;
    make_fixture(&f);
    const char *out = dir_for("manifest");
    cu_bake_report r;
    CHECK_EQ_INT(bake(&f, out, 2, true, NULL, &r), 0);
    CHECK_EQ_INT(r.images, 6);
    CHECK_EQ_INT(r.threads, 2);
    size_t n;
    char *text = slurp(out, "manifest.json", &n);
    CHECK(text != NULL);
    cJSON *root = cJSON_Parse(text);
    CHECK(root != NULL);
    const cJSON *clouds = cJSON_GetObjectItemCaseSensitive(root, "clouds");
    CHECK(cJSON_IsArray(clouds) && cJSON_GetArraySize(clouds) == 1);
    const cJSON *c = cJSON_GetArrayItem(clouds, 0);
    CHECK_STR(cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(c, "name")), "one");
    const char *hash = cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(c, "hash"));
    CHECK(hash && strlen(hash) == 16);
    const cJSON *views = cJSON_GetObjectItemCaseSensitive(c, "views");
    CHECK(cJSON_IsArray(views) && cJSON_GetArraySize(views) == 4);
    for (int i = 0; i < cJSON_GetArraySize(views); i++) {
        const cJSON *v = cJSON_GetArrayItem(views, i);
        CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(v, "index")->valuedouble, i);
        CHECK_NEAR(cJSON_GetObjectItemCaseSensitive(v, "phi")->valuedouble, 90.0 * i, 1e-9);
        const cJSON *eye = cJSON_GetObjectItemCaseSensitive(v, "eye");
        CHECK(cJSON_IsArray(eye) && cJSON_GetArraySize(eye) == 3);
        CHECK_NEAR(cJSON_GetArrayItem(eye, 1)->valuedouble, 0, 1e-12);
        const char *file = cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(v, "file"));
        char p[1024];
        snprintf(p, sizeof p, "%s/%s", out, file ? file : "");
        CHECK_MSG(file && cu_file_exists(p), "missing %s", p);
    }
    const char *keys[] = {"under", "transmittance"};
    for (int k = 0; k < 2; k++) {
        const cJSON *o = cJSON_GetObjectItemCaseSensitive(c, keys[k]);
        const char *file = cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(o, "file"));
        char p[1024];
        snprintf(p, sizeof p, "%s/%s", out, file ? file : "");
        CHECK_MSG(file && cu_file_exists(p), "missing %s", keys[k]);
    }
    const cJSON *t = cJSON_GetObjectItemCaseSensitive(c, "transmittance");
    const cJSON *m = cJSON_GetObjectItemCaseSensitive(t, "uv_from_world");
    CHECK(cJSON_IsArray(m) && cJSON_GetArraySize(m) == 2);
    /* the cloud centre maps to the middle of the map */
    double P[4] = {100, 1500, -200, 1}, uv[2] = {0, 0};
    for (int row = 0; row < 2; row++)
        for (int k = 0; k < 4; k++) uv[row] += cJSON_GetArrayItem(cJSON_GetArrayItem(m, row), k)->valuedouble * P[k];
    CHECK_NEAR(uv[0], 0.5, 1e-9);
    CHECK_NEAR(uv[1], 0.5, 1e-9);
    /* so does the ground point its shadow falls on (projected along −L) */
    cu_v3 L = cu_v3_norm(cu_v3_from(f.scene.sun.direction));
    double tg = 1500 / L.y;
    double G[4] = {100 - L.x * tg, 0, -200 - L.z * tg, 1};
    uv[0] = uv[1] = 0;
    for (int row = 0; row < 2; row++)
        for (int k = 0; k < 4; k++) uv[row] += cJSON_GetArrayItem(cJSON_GetArrayItem(m, row), k)->valuedouble * G[k];
    CHECK_NEAR(uv[0], 0.5, 1e-9);
    CHECK_NEAR(uv[1], 0.5, 1e-9);
    cJSON_Delete(root);
    free(text);
    /* the centre texel of the transmittance map is shadowed, the corner is not */
    cu_image img;
    char p[1024];
    snprintf(p, sizeof p, "%s/cloud_0_one/transmittance.png", out);
    CHECK_EQ_INT(cu_image_read_png(&img, p, NULL), 0);
    CHECK(img.rgba[(12 * 24 + 12) * 4] < 0.5f);
    CHECK(img.rgba[0] > 0.99f);
    cu_image_free(&img);
}

TEST(bake, one_and_two_threads_give_identical_bytes) {
    fixture f;
    make_fixture(&f);
    f.scene.bake.views = 5; /* 7 images: per-row split with 2 threads, per-image with more */
    const char *o1 = dir_for("t1"), *o2 = dir_for("t2"), *o3 = dir_for("t3");
    cu_bake_report r;
    CHECK_EQ_INT(bake(&f, o1, 1, true, NULL, &r), 0);
    CHECK_EQ_INT(bake(&f, o2, 2, true, NULL, &r), 0);
    CHECK_EQ_INT(bake(&f, o3, 5, true, NULL, &r), 0);
    for (int i = 0; i < NFILES; i++) {
        size_t n1 = 0, n2 = 0, n3 = 0;
        char *a = slurp(o1, FILES[i], &n1), *b = slurp(o2, FILES[i], &n2), *c = slurp(o3, FILES[i], &n3);
        CHECK_MSG(a && b && c && n1 == n2 && n1 == n3 && !memcmp(a, b, n1) && !memcmp(a, c, n1), "%s differs", FILES[i]);
        free(a);
        free(b);
        free(c);
    }
}

TEST(bake, cache_hits_on_second_run_and_misses_on_damage) {
    fixture f;
    make_fixture(&f);
    const char *cache = dir_for("cache"), *o1 = dir_for("c1"), *o2 = dir_for("c2"), *o3 = dir_for("c3");
    cu_bake_report r;
    CHECK_EQ_INT(bake(&f, o1, 2, false, cache, &r), 0);
    CHECK_EQ_INT(r.cache_misses, 1);
    CHECK_EQ_INT(r.cache_hits, 0);
    /* a moved and renamed copy shares the images: a hit */
    f.cloud[0].position[0] += 5000;
    strcpy(f.cloud[0].name, "moved");
    CHECK_EQ_INT(bake(&f, o2, 2, false, cache, &r), 0);
    CHECK_EQ_INT(r.cache_hits, 1);
    CHECK_EQ_INT(r.cache_misses, 0);
    size_t n1, n2;
    char *a = slurp(o1, "cloud_0_one/view_001.png", &n1), *b = slurp(o2, "cloud_0_moved/view_001.png", &n2);
    CHECK(a && b && n1 == n2 && !memcmp(a, b, n1));
    free(a);
    free(b);
    /* damage the entry: a miss, and the entry is rebuilt */
    char p[1024];
    cu_bake_settings s = cu_scene_cloud_bake(&f.scene, 0);
    uint64_t hash = cu_bake_hash(&f.cloud[0], &s, &f.scene.sun);
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = cache, .format = CU_BAKE_FORMAT_VERSION}, NULL);
    CHECK(dc != NULL);
    cu_cache_entry e;
    CHECK_EQ_INT(cu_disk_cache_get(dc, hash, CU_CACHE_FULL, &e), CU_CACHE_HIT);
    CHECK_EQ_INT(e.file_count, 4 + 2); /* the fixture's 4 views, under, transmittance */
    cu_cache_entry_path(&e, "view_002.png", p, sizeof p);
    cu_cache_entry_free(&e);
    cu_disk_cache_close(dc);
    CHECK_EQ_INT(cu_write_file_atomic(p, "junk", 4, NULL), 0);
    CHECK_EQ_INT(bake(&f, o3, 2, false, cache, &r), 0);
    CHECK_EQ_INT(r.cache_misses, 1);
    CHECK_EQ_INT(bake(&f, o3, 2, false, cache, &r), 0);
    CHECK_EQ_INT(r.cache_hits, 1);
    /* asking for float dumps the entry lacks: a miss */
    CHECK_EQ_INT(bake(&f, o3, 2, true, cache, &r), 0);
    CHECK_EQ_INT(r.cache_misses, 1);
}

TEST(bake, hash_tracks_what_changes_the_images) {
    fixture f;
    make_fixture(&f);
    cu_bake_settings s = cu_scene_cloud_bake(&f.scene, 0);
    uint64_t h0 = cu_bake_hash(&f.cloud[0], &s, &f.scene.sun);
    cu_cloud_desc c = f.cloud[0];
    c.position[0] = -999;
    c.position[2] = 12345;
    strcpy(c.name, "other");
    CHECK(cu_bake_hash(&c, &s, &f.scene.sun) == h0);
    c.position[1] += 1;
    CHECK(cu_bake_hash(&c, &s, &f.scene.sun) != h0);
    c = f.cloud[0];
    c.extinction *= 1.0000001;
    CHECK(cu_bake_hash(&c, &s, &f.scene.sun) != h0);
    c = f.cloud[0];
    c.yaw = 10;
    CHECK(cu_bake_hash(&c, &s, &f.scene.sun) != h0);
    cu_sun sun = f.scene.sun;
    sun.direction[0] += 0.01;
    CHECK(cu_bake_hash(&f.cloud[0], &s, &sun) != h0);
    cu_bake_settings s2 = s;
    s2.phase.g = 0.8;
    CHECK(cu_bake_hash(&f.cloud[0], &s2, &f.scene.sun) != h0);
    s2 = s;
    s2.resolution++;
    CHECK(cu_bake_hash(&f.cloud[0], &s2, &f.scene.sun) != h0);
}

/* Colour and intensity at run time (docs/time_of_day.md "Colour and intensity"): the views are baked
 * per unit I0, so a sunset tint or a dimmer sun changes neither the hash nor any byte of the bake
 * (with ambient light too, which is per unit I0), while a change of direction or of the ambient
 * level does change the hash. */
TEST(bake, tint_and_intensity_change_no_byte) {
    fixture f;
    make_fixture(&f);
    f.scene.bake.views = 3;
    f.scene.sun.ambient[0] = 0.04;
    f.scene.sun.ambient[1] = 0.02;
    cu_bake_settings s = cu_scene_cloud_bake(&f.scene, 0);
    uint64_t h0 = cu_bake_hash(&f.cloud[0], &s, &f.scene.sun);
    const char *o1 = dir_for("tint_white"), *o2 = dir_for("tint_sunset");
    cu_bake_report r;
    CHECK_EQ_INT(bake(&f, o1, 2, true, NULL, &r), 0);
    f.scene.sun.irradiance[0] = 1.0;
    f.scene.sun.irradiance[1] = 0.55;
    f.scene.sun.irradiance[2] = 0.2;
    CHECK(cu_bake_hash(&f.cloud[0], &s, &f.scene.sun) == h0);
    f.scene.sun.irradiance[0] = f.scene.sun.irradiance[1] = f.scene.sun.irradiance[2] = 0.1; /* dim */
    CHECK(cu_bake_hash(&f.cloud[0], &s, &f.scene.sun) == h0);
    f.scene.sun.irradiance[1] = 0.03;
    CHECK_EQ_INT(bake(&f, o2, 2, true, NULL, &r), 0);
    const char *files[] = {"cloud_0_one/view_000.png", "cloud_0_one/view_002.png", "cloud_0_one/under.png",
                           "cloud_0_one/transmittance.png", "cloud_0_one/view_001.pfm", "cloud_0_one/under.pfm",
                           "manifest.json"};
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        size_t n1 = 0, n2 = 0;
        char *a = slurp(o1, files[i], &n1), *b = slurp(o2, files[i], &n2);
        CHECK_MSG(a && b && n1 == n2 && !memcmp(a, b, n1), "%s differs between a white and a tinted sun", files[i]);
        free(a);
        free(b);
    }
    /* what does relight or rebake: the direction, the ambient level */
    cu_sun sun = f.scene.sun;
    sun.direction[1] += 0.05;
    CHECK(cu_bake_hash(&f.cloud[0], &s, &sun) != h0);
    sun = f.scene.sun;
    sun.ambient[0] = 0.03;
    CHECK(cu_bake_hash(&f.cloud[0], &s, &sun) != h0);
}

/* docs/time_of_day.md §7: with sun.ambient_layout split the views hold the sun's light per unit I0, a
 * unit sky's and a unit ground's in R, G, B, so no sky or ground level (nor the sun's colour)
 * changes a byte, and R + a·G + b·B is what a mixed bake at sun.ambient = (a, b) holds. */
static float *read_pfm(const char *dir, const char *name, int *n) {
    char p[1024];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    int w = 0, h = 0, ch = 0;
    float *data = NULL;
    if (cu_pfm_read(p, &w, &h, &ch, &data, NULL) || ch != 3) {
        free(data);
        return NULL;
    }
    *n = w * h;
    return data;
}

TEST(bake, ambient_split_sky_and_ground_change_no_byte) {
    fixture f;
    make_fixture(&f);
    f.scene.sun.ambient_layout = CU_AMBIENT_SPLIT;
    f.scene.sun.ambient[0] = 0.04;
    f.scene.sun.ambient[1] = 0.02;
    cu_bake_settings s = cu_scene_cloud_bake(&f.scene, 0);
    uint64_t h0 = cu_bake_hash(&f.cloud[0], &s, &f.scene.sun);
    const char *o1 = dir_for("split_a"), *o2 = dir_for("split_b"), *o3 = dir_for("split_mixed");
    cu_bake_report r;
    CHECK_EQ_INT(bake(&f, o1, 2, true, NULL, &r), 0);
    f.scene.sun.ambient[0] = 0.3; /* a brighter sky, a black ground, a sunset: the same bake */
    f.scene.sun.ambient[1] = 0.0;
    f.scene.sun.irradiance[1] = 0.55;
    CHECK(cu_bake_hash(&f.cloud[0], &s, &f.scene.sun) == h0);
    CHECK_EQ_INT(bake(&f, o2, 1, true, NULL, &r), 0); /* and 1 thread against 2 */
    for (int i = 0; i < NFILES; i++) {
        size_t n1 = 0, n2 = 0;
        char *a = slurp(o1, FILES[i], &n1), *b = slurp(o2, FILES[i], &n2);
        CHECK_MSG(a && b && n1 == n2 && !memcmp(a, b, n1), "%s differs between two skies", FILES[i]);
        if (i == NFILES - 1) CHECK_MSG(a && strstr(a, "\"sun-sky-ground\""), "manifest names no layout");
        free(a);
        free(b);
    }
    cu_sun sun = f.scene.sun;
    sun.direction[1] += 0.05;
    CHECK(cu_bake_hash(&f.cloud[0], &s, &sun) != h0); /* a new direction relights */
    sun = f.scene.sun;
    sun.ambient_layout = CU_AMBIENT_MIXED;
    CHECK(cu_bake_hash(&f.cloud[0], &s, &sun) != h0);
    /* the mixed bake at (a, b) against R + a·G + b·B of the split one */
    const double a = 0.3, b = 0.1;
    f.scene.sun.ambient_layout = CU_AMBIENT_MIXED;
    f.scene.sun.ambient[0] = a;
    f.scene.sun.ambient[1] = b;
    CHECK_EQ_INT(bake(&f, o3, 2, true, NULL, &r), 0);
    const char *views[] = {"cloud_0_one/view_002.pfm", "cloud_0_one/under.pfm"};
    for (int v = 0; v < 2; v++) {
        int n = 0, m = 0;
        float *sp = read_pfm(o1, views[v], &n), *mx = read_pfm(o3, views[v], &m);
        CHECK(sp && mx && n == m && n > 0);
        double worst = 0, amb = 0, gmax = 0, bmax = 0;
        for (int i = 0; sp && mx && n == m && i < n; i++) {
            const float *p = sp + 3 * i, *q = mx + 3 * i;
            double combo = p[0] + a * p[1] + b * p[2];
            double e = fabs(combo - q[0]) / (1e-6 + fabs(q[0]));
            if (e > worst) worst = e;
            if (fabs(q[0] - p[0]) > amb) amb = fabs(q[0] - p[0]);
            if (p[1] > gmax) gmax = p[1];
            if (p[2] > bmax) bmax = p[2];
            CHECK_MSG(q[0] == q[1] && q[1] == q[2], "%s: a mixed view is grey", views[v]);
        }
        printf("  %s: split vs mixed at ambient (%.1f, %.1f): worst relative error %.2e; ambient part up to %.4f; "
               "unit sky up to %.4f, unit ground up to %.4f\n", views[v], a, b, worst, amb, gmax, bmax);
        CHECK_MSG(worst < 1e-4, "%s: R + a·G + b·B is %.3g off the mixed bake", views[v], worst);
        CHECK(amb > 1e-3 && gmax > 0 && bmax > 0); /* the ambient light is there, in both channels */
        free(sp);
        free(mx);
    }
}

static bool pfm_all(const char *dir, const char *name, bool (*pred)(float), int *count) {
    char p[1024];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    int w, h, ch;
    float *data = NULL;
    if (cu_pfm_read(p, &w, &h, &ch, &data, NULL)) return false;
    bool ok = true;
    for (int i = 0; i < w * h * ch; i++) ok = ok && pred(data[i]);
    *count = w * h * ch;
    free(data);
    return ok;
}

static bool is_zero(float x) { return x == 0.0f; }
static bool is_finite(float x) { return isfinite(x) && x >= 0; }

/* Two light fields with the same bytes in every array (what the views are cast through). */
static bool same_light(const cu_light_field *a, const cu_light_field *b) {
    if (a->nx != b->nx || a->ny != b->ny || a->nz != b->nz || a->ms_view_count != b->ms_view_count) return false;
    const size_t n = (size_t)a->nx * (size_t)a->ny * (size_t)a->nz;
    const size_t nv = (size_t)a->ms_view_count * (size_t)a->ms_view_nx * (size_t)a->ms_view_ny * (size_t)a->ms_view_nz;
    const float *x[6] = {a->direct, a->ms, a->ambient, a->ambient_sky_unit, a->ambient_ground_unit, a->ms_view};
    const float *y[6] = {b->direct, b->ms, b->ambient, b->ambient_sky_unit, b->ambient_ground_unit, b->ms_view};
    for (int k = 0; k < 6; k++) {
        if (!x[k] != !y[k]) return false;
        if (x[k] && memcmp(x[k], y[k], (k == 5 ? nv : n) * sizeof(float))) return false;
    }
    return true;
}

/* A relight from the kept (unlit) grid has the bytes of a load for the new sun, the ambient light
 * (copied from the kept volume when its inputs are the same) included; with other ambient
 * radiances it is computed again, and still matches a load. Photons, per-view tallies, both
 * ambient layouts. */
TEST(bake, relight_has_the_bytes_of_a_load) {
    for (int layout = 0; layout < 2; layout++) {
        fixture f;
        make_fixture(&f);
        f.scene.bake.orders = 4;
        f.scene.bake.ms_photons = 4096;
        f.scene.bake.ms_voxels = 10;
        f.scene.bake.ms_phase = CU_MS_VIEWS;
        f.scene.sun.ambient_layout = layout ? CU_AMBIENT_SPLIT : CU_AMBIENT_MIXED;
        f.scene.sun.ambient[0] = 0.04;
        f.scene.sun.ambient[1] = 0.02;
        cu_bake_settings s = cu_scene_cloud_bake(&f.scene, 0);
        cu_error err = {0};
        cu_cloud_volume shape, re, ref;
        CHECK_MSG(cu_cloud_volume_load(&shape, &f.cloud[0], &s, &f.scene.sun, 2, false, NULL, &err) == 0, "%s", err.msg);
        CHECK(shape.light.ambient || shape.light.ambient_sky_unit);
        cu_cloud_volume_unlight(&shape);
        CHECK(!shape.light.direct && !shape.light.ms && !shape.light.ms_view);
        for (int step = 0; step < 2; step++) {
            cu_sun sun = f.scene.sun;
            sun.direction[0] = 0.3;
            sun.direction[1] = 0.8;
            sun.direction[2] = 0.2;
            if (step) sun.ambient[0] = 0.1, sun.ambient[1] = 0.05; /* other ambient inputs: computed again */
            CHECK_MSG(cu_cloud_volume_relight(&re, &shape, &f.cloud[0], &s, &sun, 1, false, NULL, &err) == 0, "%s", err.msg);
            CHECK_MSG(cu_cloud_volume_load(&ref, &f.cloud[0], &s, &sun, 2, false, NULL, &err) == 0, "%s", err.msg);
            CHECK_MSG(same_light(&re.light, &ref.light), "layout %d step %d: the relight differs from a load", layout, step);
            /* step 1 fails if the ambient light were copied for other radiances */
            cu_cloud_volume_unload(&re);
            cu_cloud_volume_unload(&ref);
        }
        cu_cloud_volume_unload(&shape);
    }
}

TEST(bake, sun_below_horizon_and_zero_albedo) {
    fixture f;
    make_fixture(&f);
    f.scene.sun.direction[0] = 0.3;
    f.scene.sun.direction[1] = -0.9;
    f.scene.sun.direction[2] = 0.3;
    const char *out = dir_for("night");
    cu_bake_report r;
    CHECK_EQ_INT(bake(&f, out, 2, true, NULL, &r), 0);
    int n = 0;
    CHECK(pfm_all(out, "cloud_0_one/view_001.pfm", is_zero, &n) && n > 0);
    CHECK(pfm_all(out, "cloud_0_one/under.pfm", is_zero, &n));
    CHECK(pfm_all(out, "cloud_0_one/view_001_alpha.pfm", is_finite, &n));
    CHECK(pfm_all(out, "cloud_0_one/transmittance.pfm", is_finite, &n));
    /* sun at the horizon: finite */
    f.scene.sun.direction[1] = 0;
    CHECK_EQ_INT(bake(&f, out, 2, true, NULL, &r), 0);
    CHECK(pfm_all(out, "cloud_0_one/view_001.pfm", is_finite, &n));
    /* daylight, ω = 0: alpha but no light */
    f.scene.sun.direction[1] = 0.8;
    f.cloud[0].albedo = 0;
    CHECK_EQ_INT(bake(&f, out, 2, true, NULL, &r), 0);
    CHECK(pfm_all(out, "cloud_0_one/view_000.pfm", is_zero, &n));
    CHECK(!pfm_all(out, "cloud_0_one/view_000_alpha.pfm", is_zero, &n));
    f.cloud[0].albedo = 1;
    CHECK_EQ_INT(bake(&f, out, 2, true, NULL, &r), 0);
    CHECK(!pfm_all(out, "cloud_0_one/view_000.pfm", is_zero, &n));
}

TEST(bake, empty_one_voxel_and_bad_settings) {
    fixture f;
    make_fixture(&f);
    f.cloud[0].ellipsoid_count = 0;
    cu_bake_report r;
    CHECK_EQ_INT(bake(&f, dir_for("empty"), 2, true, NULL, &r), 0);
    int n;
    CHECK(pfm_all(dir_for("empty"), "cloud_0_one/view_000_alpha.pfm", is_zero, &n));
    f.cloud[0].ellipsoid_count = 1;
    f.scene.bake.voxels = 1;
    CHECK_EQ_INT(bake(&f, dir_for("onevox"), 2, true, NULL, &r), 0);
    CHECK(!pfm_all(dir_for("onevox"), "cloud_0_one/under_alpha.pfm", is_zero, &n));
    f.scene.bake.voxels = 20;
    f.scene.bake.views = 0;
    cu_bake_desc d = {.scene = &f.scene, .out_dir = dir_for("bad"), .threads = 1};
    cu_error err = {0};
    CHECK_EQ_INT(cu_bake_scene(&d, &r, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "views") != NULL);
}

TEST(bake, select_makes_only_the_chosen_products) {
    fixture f;
    make_fixture(&f);
    const char *out = dir_for("sel");
    cu_bake_select sel = {.products = CU_BAKE_TRANS, .trans_resolution = 16};
    cu_bake_desc d = {.scene = &f.scene, .out_dir = out, .threads = 2, .select = &sel};
    cu_bake_report r;
    cu_error err = {0};
    CHECK_EQ_INT(cu_bake_scene(&d, &r, &err), 0);
    CHECK_EQ_INT(r.ring_views, 0);
    CHECK_EQ_INT(r.under_views, 0);
    CHECK_EQ_INT(r.transmittance_maps, 1);
    CHECK_EQ_INT(r.images, 1);
    CHECK_EQ_INT(r.t.images, 1);
    CHECK(r.t.samples == 0); /* the transmittance map counts no radiance samples */
    char p[1024];
    snprintf(p, sizeof p, "%s/cloud_0_one/transmittance.png", out);
    cu_image img = {0};
    CHECK_EQ_INT(cu_image_read_png(&img, p, NULL), 0);
    CHECK_EQ_INT(img.width, 16);
    cu_image_free(&img);
    snprintf(p, sizeof p, "%s/cloud_0_one/view_000.png", out);
    CHECK(!cu_file_exists(p));
    size_t n = 0;
    char *text = slurp(out, "manifest.json", &n);
    cJSON *m = text ? cJSON_Parse(text) : NULL;
    free(text);
    const cJSON *c = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(m, "clouds"), 0);
    CHECK_EQ_INT(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(c, "views")), 0);
    CHECK(cJSON_IsNull(cJSON_GetObjectItemCaseSensitive(c, "under")));
    const cJSON *t = cJSON_GetObjectItemCaseSensitive(c, "transmittance");
    CHECK(cJSON_IsObject(t) && cJSON_GetObjectItemCaseSensitive(t, "resolution")->valuedouble == 16);
    CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(c, "ring_count")->valuedouble, 4);
    cJSON_Delete(m);
    /* nothing selected: no work at all, the cloud still listed */
    sel.products = 0;
    CHECK_EQ_INT(cu_bake_scene(&d, &r, &err), 0);
    CHECK_EQ_INT(r.images + r.t.images + r.t.ellipsoids, 0);
    CHECK(r.t.samples == 0);
    CHECK(!cu_file_exists(p));
    snprintf(p, sizeof p, "%s/cloud_0_one/transmittance.png", out);
    CHECK(!cu_file_exists(p)); /* the earlier map is removed: the folder holds what the manifest names */
}

/* bake.ms_cell (docs/light.md §10, "Session 7, large clouds"): a cloud whose ms cells are within
 * it keeps its hash and grid; one whose cells are larger gets the finer grid with the photons per
 * cell kept, the same light as those settings given directly. */
TEST(bake, ms_cell_refines_only_large_cells) {
    fixture f;
    make_fixture(&f);
    f.scene.bake.orders = 4;
    f.scene.bake.ms_photons = 1000;
    f.scene.bake.ms_voxels = 5; /* f = 4 on the fixture's 20 voxels */
    f.scene.bake.ms_phase = CU_MS_VIEWS;
    cu_bake_settings s = cu_scene_cloud_bake(&f.scene, 0);
    int n[3];
    double v = 0;
    CHECK(cu_cloud_grid_shape(&f.cloud[0], s.voxels, n, &v));
    CHECK_EQ_INT(n[0] > n[1] ? (n[0] > n[2] ? n[0] : n[2]) : (n[1] > n[2] ? n[1] : n[2]), 20);
    uint64_t h0 = cu_bake_hash(&f.cloud[0], &s, &f.scene.sun);
    cu_bake_settings wide = s, fine = s, direct = s;
    wide.ms_cell = 4 * v * 1.01; /* the cells (4 voxels) fit: nothing changes */
    CHECK(cu_bake_hash(&f.cloud[0], &wide, &f.scene.sun) == h0);
    fine.ms_cell = 2.5 * v; /* f 2: 10 cells a side, 8 times the photons */
    CHECK(cu_bake_hash(&f.cloud[0], &fine, &f.scene.sun) != h0);
    direct.ms_voxels = 10;
    direct.ms_photons = 8000;
    int mv = 0, mp = 0;
    CHECK(!cu_bake_ms_grid(&f.cloud[0], &wide, &mv, &mp) && mv == 5 && mp == 1000);
    CHECK(cu_bake_ms_grid(&f.cloud[0], &fine, &mv, &mp));
    CHECK_MSG(mv == 10 && mp == 8000, "cu_bake_ms_grid: %d cells, %d photons", mv, mp);
    cu_error err = {0};
    cu_cloud_volume a, b, c;
    CHECK_MSG(cu_cloud_volume_load(&a, &f.cloud[0], &wide, &f.scene.sun, 2, false, NULL, &err) == 0, "%s", err.msg);
    CHECK_MSG(cu_cloud_volume_load(&b, &f.cloud[0], &fine, &f.scene.sun, 2, false, NULL, &err) == 0, "%s", err.msg);
    CHECK_MSG(cu_cloud_volume_load(&c, &f.cloud[0], &direct, &f.scene.sun, 1, false, NULL, &err) == 0, "%s", err.msg);
    CHECK_MSG(same_light(&b.light, &c.light), "ms_cell: not the light of ms_voxels 10 with 8000 photons");
    CHECK_MSG(!same_light(&a.light, &b.light), "ms_cell: the finer grid gave the coarse one's light");
    cu_cloud_volume_unload(&a);
    cu_cloud_volume_unload(&b);
    cu_cloud_volume_unload(&c);
}
