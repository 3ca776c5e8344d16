/* test_scene.c — scene files (docs/scene.md: format, limits, paths).
 *
 * Every class of malformed scene has its own case that asserts exit status 2 and the exact
 * "file:line:col:" prefix, counted by hand from the files in tests/data/scenes. The round-trip
 * cases run over every file in assets/scenes, so a new asset is covered without a new test.
 */
#include <dirent.h>
#include <fcntl.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/log.h"
#include "core/util.h"
#include "scene/scene.h"
#include "scene/scene_path.h"
#include "solar/solar.h"
#include "terrain/terrain.h"
#include "tests/test.h"

#define DATA CUMULUS_SOURCE_DIR "/tests/data/scenes/"

/* Loads a malformed file and checks status 2 and that the message starts with
 * "<file>:<where>: " and contains `what`. */
static void expect_error(const char *file, const char *where, const char *what) {
    char path[1024], prefix[1200];
    snprintf(path, sizeof path, DATA "%s", file);
    snprintf(prefix, sizeof prefix, "%s:%s: ", path, where);
    cu_scene s;
    cu_error err = {0};
    cu_test_capture_begin();
    cu_status st = cu_scene_load_file(&s, path, &err);
    cu_test_capture_end();
    CHECK_EQ_INT(st, CU_EXIT_INPUT);
    CHECK_EQ_INT(err.status, CU_EXIT_INPUT);
    CHECK_MSG(strncmp(err.msg, prefix, strlen(prefix)) == 0, "message \"%s\" does not start with \"%s\"", err.msg, prefix);
    CHECK_MSG(strstr(err.msg, what) != NULL, "message \"%s\" lacks \"%s\"", err.msg, what);
    /* A failed load leaves nothing allocated and the scene zeroed. */
    CHECK(s.clouds == NULL && s.cloud_count == 0);
}

TEST(scene, default_scene_has_clouds_and_valley) {
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_default(&s, &err), 0);
    CHECK_MSG(s.cloud_count >= 6 && s.cloud_count <= 8, "%d clouds", s.cloud_count);
    for (int i = 0; i < s.cloud_count; i++) {
        CHECK_MSG(s.clouds[i].ellipsoid_count >= 4 && s.clouds[i].ellipsoid_count <= 12, "cloud %d: %d ellipsoids", i,
                  s.clouds[i].ellipsoid_count);
        CHECK(s.clouds[i].extinction >= 0.01 && s.clouds[i].extinction <= 0.03);
    }
    CHECK(s.has_terrain);
    CHECK(s.terrain.size >= 8000 && s.terrain.size <= 32000); /* a valley between hills, km scale */
    CHECK_EQ_INT(s.terrain.resolution, 257);
    double elev = asin(s.sun.direction[1]) * 180.0 / M_PI;
    CHECK_MSG(elev >= 20 && elev <= 30, "sun elevation %g", elev);
    CHECK_EQ_INT(s.shadows, CU_SHADOWS_PHYSICAL);
    CHECK_STR(s.path, "");
    cu_scene_free(&s);
    CHECK(s.clouds == NULL);
}

TEST(scene, embedded_text_equals_asset_file) {
    cu_error err = {0};
    size_t len = 0;
    char *file = cu_read_file(CUMULUS_SOURCE_DIR "/assets/scenes/default.json", &len, 0, &err);
    CHECK(file != NULL);
    if (!file) return;
    CHECK_EQ_INT(strlen(cu_scene_default_text()), len);
    CHECK(strcmp(cu_scene_default_text(), file) == 0);
    free(file);
}

/* load → save → load → save byte-identical, for every asset; the assets are canonical too
 * (saving one reproduces the file), so the default scene's JSON is its own saved form. */
TEST(scene, round_trip_every_asset_byte_identical) {
    DIR *d = opendir(CUMULUS_SOURCE_DIR "/assets/scenes");
    CHECK(d != NULL);
    if (!d) return;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        size_t l = strlen(e->d_name);
        if (l < 6 || strcmp(e->d_name + l - 5, ".json") != 0) continue;
        char path[1024];
        snprintf(path, sizeof path, "%s/assets/scenes/%s", CUMULUS_SOURCE_DIR, e->d_name);
        cu_scene a, b;
        cu_error err = {0};
        CHECK_MSG(cu_scene_load_file(&a, path, &err) == 0, "%s: %s", e->d_name, err.msg);
        char *t1 = cu_scene_to_json(&a);
        CHECK(t1 != NULL);
        CHECK_MSG(cu_scene_load_memory(&b, t1, strlen(t1), "saved", &err) == 0, "%s: %s", e->d_name, err.msg);
        char *t2 = cu_scene_to_json(&b);
        CHECK(t2 && strcmp(t1, t2) == 0);
        CHECK(cu_reflect_equal(&cu_type_scene, &a, &b));
        size_t flen = 0;
        char *file = cu_read_file(path, &flen, 0, &err);
        CHECK_MSG(file && strcmp(file, t1) == 0, "%s is not in canonical form (run cumulus scene format)", e->d_name);
        free(file);
        free(t1);
        free(t2);
        cu_scene_free(&a);
        cu_scene_free(&b);
        n++;
    }
    closedir(d);
    CHECK_MSG(n >= 4, "only %d scenes in assets/scenes", n);
}

TEST(scene, save_file_is_atomic_and_reloads) {
    cu_scene s, r;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_default(&s, &err), 0);
    char path[700];
    snprintf(path, sizeof path, "%s/saved.json", cu_test_tmpdir());
    CHECK_EQ_INT(cu_scene_save_file(&s, path, &err), 0);
    CHECK_EQ_INT(cu_scene_load_file(&r, path, &err), 0);
    CHECK(cu_reflect_equal(&cu_type_scene, &s, &r));
    CHECK_STR(r.path, path);
    cu_scene_free(&r);
    /* A failed write leaves the old file. */
    int keep = s.cloud_count;
    s.cloud_count = 1;
    cu_fault_io_countdown = 1;
    CHECK_EQ_INT(cu_scene_save_file(&s, path, &err), CU_EXIT_IO);
    cu_fault_io_countdown = 0;
    s.cloud_count = keep;
    cu_scene_free(&s);
    CHECK_EQ_INT(cu_scene_load_file(&r, path, &err), 0);
    CHECK_MSG(r.cloud_count >= 6, "%d clouds after a failed save", r.cloud_count);
    cu_scene_free(&r);
}

TEST(scene, number_formatting_shortest_round_trip) {
    const char *text = "{\"version\": 1, \"sun\": {\"direction\": [0.1, 0.2, 0.3]},"
                       " \"bake\": {\"view_distance\": 1234.5678901234567, \"ray_step\": 0.1},"
                       " \"camera\": {\"eye\": [1e-7, 100000, -0.0], \"look\": [1, 2, 3], \"far\": 12345678}}";
    cu_scene s, r;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_memory(&s, text, strlen(text), "n.json", &err), 0);
    char *t = cu_scene_to_json(&s);
    CHECK(strstr(t, "\"view_distance\": 1234.5678901234567,") != NULL);
    CHECK(strstr(t, "\"ray_step\": 0.1,") != NULL);
    CHECK(strstr(t, "\"eye\": [1e-07, 100000, -0]") != NULL);
    CHECK(strstr(t, "\"far\": 12345678") != NULL);
    CHECK(strstr(t, "\"terrain\"") == NULL); /* absent stays absent */
    CHECK(!s.has_terrain);
    CHECK_EQ_INT(cu_scene_load_memory(&r, t, strlen(t), "t.json", &err), 0);
    CHECK(memcmp(r.sun.direction, s.sun.direction, sizeof r.sun.direction) == 0);
    CHECK(cu_reflect_equal(&cu_type_scene, &s, &r));
    free(t);
    cu_scene_free(&s);
    cu_scene_free(&r);
}

TEST(scene, sun_direction_normalised) {
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_file(&s, DATA "cloud_bake.json", &err), 0);
    CHECK_NEAR(s.sun.direction[0], 0.6, 1e-15);
    CHECK_NEAR(s.sun.direction[1], 0.8, 1e-15);
    CHECK_NEAR(s.sun.direction[2], 0.0, 0);
    cu_scene_free(&s);
}

/* sun.time (docs/scene.md "sun.time"): sets the direction on load from systems/solar, saves and
 * reloads to the same bits, replaces a direction given beside it, and is absent by default. */
TEST(scene, sun_time_sets_direction) {
    const char *text = "{\"version\": 1, \"sun\": {\"time\": {\"hours\": 9.5, \"latitude\": 47, \"day\": 200}},"
                       " \"camera\": {\"eye\": [0, 10, 0], \"look\": [1, 10, 0]}}";
    cu_scene s, r;
    cu_error err = {0};
    CHECK_MSG(cu_scene_load_memory(&s, text, strlen(text), "t.json", &err) == 0, "%s", err.msg);
    cu_solar at;
    CHECK(cu_solar_at(9.5, 47, 200, &at));
    CHECK(s.sun.has_time);
    CHECK(memcmp(s.sun.direction, at.direction, sizeof at.direction) == 0);
    CHECK(s.sun.direction[0] > 0 && s.sun.direction[1] > 0); /* a summer morning: east, above the horizon */
    char *t = cu_scene_to_json(&s);
    CHECK(strstr(t, "\"time\": {\"hours\": 9.5, \"latitude\": 47, \"day\": 200}") != NULL);
    CHECK_MSG(cu_scene_load_memory(&r, t, strlen(t), "saved", &err) == 0, "%s", err.msg);
    CHECK(cu_reflect_equal(&cu_type_scene, &s, &r));
    char *t2 = cu_scene_to_json(&r);
    CHECK_STR(t, t2); /* load → save is a fixed point */
    free(t);
    free(t2);
    cu_scene_free(&r);
    /* time beside a direction: the time wins; a night time gives y < 0 */
    const char *both = "{\"version\": 1, \"sun\": {\"direction\": [0, 1, 0], \"time\": {\"hours\": 0, \"latitude\": 60, \"day\": 355}},"
                       " \"camera\": {\"eye\": [0, 10, 0], \"look\": [1, 10, 0]}}";
    CHECK_MSG(cu_scene_load_memory(&r, both, strlen(both), "b.json", &err) == 0, "%s", err.msg);
    CHECK(r.sun.direction[1] < -0.5 && isfinite(r.sun.direction[0]));
    cu_scene_free(&r);
    cu_scene_free(&s);
    /* out of range and missing both */
    const char *bad = "{\"version\": 1, \"sun\": {\"time\": {\"day\": 367}}, \"camera\": {\"eye\": [0, 10, 0], \"look\": [1, 10, 0]}}";
    cu_test_capture_begin();
    CHECK_EQ_INT(cu_scene_load_memory(&r, bad, strlen(bad), "bad.json", &err), CU_EXIT_INPUT);
    cu_test_capture_end();
    CHECK_MSG(strstr(err.msg, "bad.json:1:") == err.msg && strstr(err.msg, "sun.time.day") != NULL, "%s", err.msg);
    const char *none = "{\"version\": 1, \"sun\": {}, \"camera\": {\"eye\": [0, 10, 0], \"look\": [1, 10, 0]}}";
    cu_test_capture_begin();
    CHECK_EQ_INT(cu_scene_load_memory(&r, none, strlen(none), "none.json", &err), CU_EXIT_INPUT);
    cu_test_capture_end();
    CHECK_MSG(strstr(err.msg, "none.json:1:") == err.msg && strstr(err.msg, "needs a direction") != NULL, "%s", err.msg);
    /* absent by default: the default scene has no time and saves none */
    CHECK_EQ_INT(cu_scene_load_default(&s, &err), 0);
    CHECK(!s.sun.has_time);
    t = cu_scene_to_json(&s);
    CHECK(strstr(t, "\"time\"") == NULL);
    free(t);
    cu_scene_free(&s);
}

TEST(scene, cloud_bake_inherits_scene_bake) {
    cu_scene s, r;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_file(&s, DATA "cloud_bake.json", &err), 0);
    CHECK_EQ_INT(s.cloud_count, 3);
    cu_bake_settings p = cu_scene_cloud_bake(&s, 0), f = cu_scene_cloud_bake(&s, 1), i = cu_scene_cloud_bake(&s, 2);
    CHECK(!s.clouds[0].has_bake && s.clouds[1].has_bake && s.clouds[2].has_bake && s.clouds[2].has_phase);
    CHECK_EQ_INT(p.views, 16);
    CHECK_EQ_INT(p.voxels, 64);
    CHECK_EQ_INT(p.phase.model, CU_PHASE_HENYEY_GREENSTEIN);
    CHECK_NEAR(p.phase.g, 0.7, 0);
    /* "fine" overrides voxels and phase.g; the rest comes from the scene. */
    CHECK_EQ_INT(f.voxels, 200);
    CHECK_EQ_INT(f.views, 16);
    CHECK_EQ_INT(f.resolution, 128);
    CHECK_EQ_INT(f.orders, 3);
    CHECK_EQ_INT(f.phase.model, CU_PHASE_HENYEY_GREENSTEIN);
    CHECK_NEAR(f.phase.g, 0.9, 0);
    /* "iso" overrides views in bake and the model in a cloud-level phase. */
    CHECK_EQ_INT(i.views, 8);
    CHECK_EQ_INT(i.voxels, 64);
    CHECK_EQ_INT(i.phase.model, CU_PHASE_ISOTROPIC);
    CHECK_NEAR(i.phase.g, 0.7, 0);
    CHECK(s.camera.has_bounds);
    CHECK_NEAR(s.camera.bounds.max[1], 20, 0);
    /* Saved overrides hold only what differs, so they keep inheriting. */
    char *t = cu_scene_to_json(&s);
    CHECK(strstr(t, "\"voxels\": 200,") != NULL);
    CHECK(strstr(t, "\"phase\": {\"g\": 0.9}") != NULL);
    CHECK(strstr(t, "\"phase\": {\"model\": \"isotropic\"}") != NULL);
    CHECK_EQ_INT(cu_scene_load_memory(&r, t, strlen(t), "t.json", &err), 0);
    for (int k = 0; k < 3; k++) {
        cu_bake_settings a = cu_scene_cloud_bake(&s, k), b = cu_scene_cloud_bake(&r, k);
        CHECK(cu_reflect_equal(&cu_type_bake, &a, &b));
    }
    /* Changing the scene's bake reaches the clouds that did not override the key. */
    r.bake.orders = 5;
    CHECK_EQ_INT(cu_scene_cloud_bake(&r, 0).orders, 5);
    free(t);
    cu_scene_free(&s);
    cu_scene_free(&r);
}

TEST(scene, defaults_through_reflection) {
    cu_scene s;
    cu_scene_defaults(&s);
    CHECK_EQ_INT(s.bake.views, 32);
    CHECK_EQ_INT(s.bake.resolution, 256);
    CHECK_EQ_INT(s.bake.voxels, 100);
    CHECK_EQ_INT(s.bake.orders, 3);
    CHECK_NEAR(s.bake.phase.g, 0.85, 0);
    CHECK_NEAR(s.camera.fov, 60, 0);
    CHECK(!s.has_terrain);
    CHECK_EQ_INT(s.version, CU_SCENE_VERSION);
    cu_scene_free(&s);
}

TEST(scene, error_syntax) { expect_error("syntax_error.json", "4:3", "JSON syntax error"); }
TEST(scene, error_wrong_type) { expect_error("wrong_type.json", "4:34", "expected a number, found a string (bake.voxels)"); }
TEST(scene, error_missing_required_key) {
    expect_error("missing_key.json", "6:48", "missing required key 'radii' (clouds[0].ellipsoids[1])");
}
TEST(scene, error_out_of_range) {
    expect_error("out_of_range.json", "5:15", "value 600 is out of range [1, 512] voxels (bake.voxels)");
}
TEST(scene, error_not_finite) { expect_error("not_finite.json", "5:59", "not finite (NaN and infinities are not allowed) (clouds[0].extinction)"); }
TEST(scene, error_bad_version) { expect_error("bad_version.json", "2:14", "unsupported scene version 2"); }
TEST(scene, error_duplicate_cloud_names) {
    expect_error("duplicate_names.json", "7:14", "duplicate cloud name \"a\" (also clouds[0]) (clouds[2].name)");
}
TEST(scene, error_duplicate_key) { expect_error("duplicate_key.json", "6:3", "duplicate key 'shadows'"); }
TEST(scene, error_zero_sun_direction) { expect_error("zero_sun.json", "3:24", "must not be zero (sun.direction)"); }
TEST(scene, error_bad_enum) { expect_error("bad_enum.json", "4:14", "\"soft\" is not one of \"physical\", \"paper\", \"off\""); }

TEST(scene, warning_unknown_key) {
    cu_scene s;
    cu_error err = {0};
    cu_test_capture_begin();
    cu_status st = cu_scene_load_file(&s, DATA "unknown_key.json", &err);
    char log[2048];
    snprintf(log, sizeof log, "%s", cu_test_capture_text());
    cu_test_capture_end();
    CHECK_EQ_INT(st, 0);
    CHECK_STR(log, "SCENE: " DATA "unknown_key.json:5:45: unknown key 'colour' ignored (clouds[0].colour)\n");
    CHECK_EQ_INT(s.cloud_count, 1);
    cu_scene_free(&s);
}

static int make_deep(char *text, size_t cap, int levels) {
    int n = snprintf(text, cap, "{\"version\": 1, \"x\": ");
    for (int i = 0; i < levels; i++) text[n++] = '[';
    for (int i = 0; i < levels; i++) text[n++] = ']';
    text[n++] = '}';
    text[n] = 0;
    return n;
}

TEST(scene, error_too_deep) {
    char text[400];
    int n = make_deep(text, sizeof text, 64); /* 65 levels with the outer object */
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_memory(&s, text, (size_t)n, "deep.json", &err), CU_EXIT_INPUT);
    CHECK_STR(err.msg, "deep.json:1:84: nesting deeper than 64 levels");
    /* One level less gets past the depth check (and fails later, for the missing sun). */
    n = make_deep(text, sizeof text, 63);
    cu_test_capture_begin();
    cu_status st = cu_scene_load_memory(&s, text, (size_t)n, "deep.json", &err);
    cu_test_capture_end();
    CHECK_EQ_INT(st, CU_EXIT_INPUT);
    CHECK_STR(err.msg, "deep.json:1:1: missing required key 'sun' (top level)");
}

TEST(scene, error_too_large) {
    char path[700];
    snprintf(path, sizeof path, "%s/huge.json", cu_test_tmpdir());
    int fd = open(path, O_CREAT | O_TRUNC | O_WRONLY, 0644);
    CHECK(fd >= 0);
    if (fd < 0) return;
    CHECK(ftruncate(fd, (off_t)CU_MAX_SCENE_BYTES + 1) == 0); /* sparse: no disk used */
    close(fd);
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_file(&s, path, &err), CU_EXIT_INPUT);
    char want[900];
    snprintf(want, sizeof want, "%s:1:1: scene is 67108865 bytes, larger than the limit of 67108864 bytes", path);
    CHECK_STR(err.msg, want);
    unlink(path);
}

TEST(scene, error_limits_from_tables) {
    /* The limits come from the tables: one value past each is refused. */
    const char *cases[][2] = {
        {"\"bake\": {\"voxels\": 513}", "bake.voxels"},
        {"\"bake\": {\"views\": 1025}", "bake.views"},
        {"\"bake\": {\"resolution\": 4097}", "bake.resolution"},
        {"\"bake\": {\"orders\": 17}", "bake.orders"},
        {"\"bake\": {\"orders\": 65, \"ms_photons\": 1000}", "bake.orders"},
        {"\"bake\": {\"ms_phase\": \"flux\"}", "bake.ms_phase"},
        {"\"bake\": {\"voxels\": 200, \"ms_photons\": 1000}", "bake.ms_voxels"},
        {"\"bake\": {\"ms_photons\": 10000001}", "bake.ms_photons"},
        {"\"bake\": {\"ms_cell\": -1}", "bake.ms_cell"},
        {"\"bake\": {\"ms_cell\": 60, \"ms_photons\": 1000}", "bake.ms_cell"},
        {"\"bake\": {\"phase\": {\"g\": 1}}", "bake.phase.g"},
        {"\"bake\": {\"views\": 2.5}", "bake.views"},
        {"\"clouds\": [{\"name\": \"a\", \"position\": [0, 0, 0], \"albedo\": 1.5, \"ellipsoids\": [{\"radii\": [1, 1, 1]}]}]", "clouds[0].albedo"},
        {"\"clouds\": [{\"name\": \"a\", \"position\": [0, 0, 0], \"extinction\": -1, \"ellipsoids\": [{\"radii\": [1, 1, 1]}]}]", "clouds[0].extinction"},
        {"\"clouds\": [{\"name\": \"a\", \"position\": [0, 0, 0], \"ellipsoids\": [{\"radii\": [1, 0, 1]}]}]", "clouds[0].ellipsoids[0].radii[1]"},
        {"\"clouds\": [{\"name\": \"a\", \"position\": [0, 0, 0], \"ellipsoids\": [{\"radii\": [1, 1, 1], \"density_center\": -0.1}]}]", "clouds[0].ellipsoids[0].density_center"},
        {"\"clouds\": [{\"name\": \"a\", \"position\": [0, 0], \"ellipsoids\": [{\"radii\": [1, 1, 1]}]}]", "clouds[0].position"},
        {"\"clouds\": [{\"name\": \"../a\", \"position\": [0, 0, 0], \"ellipsoids\": [{\"radii\": [1, 1, 1]}]}]", "clouds[0].name"},
        {"\"clouds\": [{\"name\": \"a\", \"position\": [0, 0, 0], \"ellipsoids\": []}]", "clouds[0].ellipsoids"},
        {"\"terrain\": {\"roughness\": 0}", "terrain.roughness"},
        {"\"shadows\": 1", "shadows"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        char text[1024];
        snprintf(text, sizeof text,
                 "{\"version\": 1, \"sun\": {\"direction\": [0, 1, 0]}, \"camera\": {\"eye\": [0, 0, 0], \"look\": [1, 0, 0]}, %s}",
                 cases[k][0]);
        cu_scene s;
        cu_error err = {0};
        CHECK_EQ_INT(cu_scene_load_memory(&s, text, strlen(text), "lim.json", &err), CU_EXIT_INPUT);
        char want[128];
        snprintf(want, sizeof want, "(%s)", cases[k][1]);
        CHECK_MSG(strncmp(err.msg, "lim.json:1:", 11) == 0 && strstr(err.msg, want), "case %zu: %s", k, err.msg);
    }
    /* Ellipsoids per cloud: 4097 is refused at the 4097th element. */
    size_t cap = 64 + 4097 * 24;
    char *big = malloc(cap);
    size_t n = (size_t)snprintf(big, cap, "{\"version\": 1, \"sun\": {\"direction\": [0, 1, 0]}, "
                                          "\"camera\": {\"eye\": [0, 0, 0], \"look\": [1, 0, 0]}, "
                                          "\"clouds\": [{\"name\": \"a\", \"position\": [0, 0, 0], \"ellipsoids\": [");
    for (int i = 0; i < 4097; i++) n += (size_t)snprintf(big + n, cap - n, "%s{\"radii\": [1, 1, 1]}", i ? "," : "");
    n += (size_t)snprintf(big + n, cap - n, "]}]}");
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_memory(&s, big, n, "many.json", &err), CU_EXIT_INPUT);
    CHECK_MSG(strstr(err.msg, "more than 4096 elements") && strstr(err.msg, "(clouds[0].ellipsoids)"), "%s", err.msg);
    free(big);
}

TEST(scene, path_resolution_refuses_escapes) {
    cu_scene s;
    memset(&s, 0, sizeof s);
    snprintf(s.path, sizeof s.path, "/data/scenes/valley.json");
    char out[256];
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "tex/sky.png", out, sizeof out, false, &err), 0);
    CHECK_STR(out, "/data/scenes/tex/sky.png");
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "a/./b/../c.png", out, sizeof out, false, &err), 0);
    CHECK_STR(out, "/data/scenes/a/c.png");
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "../secret.json", out, sizeof out, false, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "leaves the scene's folder") != NULL);
    CHECK_STR(out, "");
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "a/../../x", out, sizeof out, false, &err), CU_EXIT_INPUT);
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "/etc/passwd", out, sizeof out, false, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "absolute paths are refused") != NULL);
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "", out, sizeof out, false, &err), CU_EXIT_INPUT);
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "a/..", out, sizeof out, false, &err), CU_EXIT_INPUT);
    /* --allow-any-path */
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "/etc/passwd", out, sizeof out, true, &err), 0);
    CHECK_STR(out, "/etc/passwd");
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "../other/x.png", out, sizeof out, true, &err), 0);
    CHECK_STR(out, "/data/scenes/../other/x.png");
    /* Too small an output buffer is an error, never a truncated path. */
    char tiny[8];
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "tex/sky.png", tiny, sizeof tiny, false, &err), CU_EXIT_INPUT);
    /* A scene from memory resolves against the current folder. */
    s.path[0] = 0;
    CHECK_EQ_INT(cu_scene_resolve_path(&s, "x.png", out, sizeof out, false, &err), 0);
    CHECK_STR(out, "x.png");
}

/* A message of a failed load is "NAME:LINE:COL: ..." with LINE, COL >= 1. */
static bool has_position_prefix(const char *msg, const char *name) {
    size_t n = strlen(name);
    if (strncmp(msg, name, n) != 0 || msg[n] != ':') return false;
    const char *p = msg + n + 1;
    for (int part = 0; part < 2; part++) {
        char *end;
        long v = strtol(p, &end, 10);
        if (end == p || v < 1 || *end != ':') return false;
        p = end + 1;
    }
    return *p == ' ';
}

/* Deterministic mutations of real scenes (byte changes, truncation, inserted structure and
 * special numbers): every load ends in success or status 2 with a position, never a crash, and
 * whatever loads round-trips byte-identically. Complements the libFuzzer target (docs/reliability.md). */
TEST(scene, mutations_never_crash) {
    static const char *inserts[] = {"1e999", "-1e999", "[", "{", "]", "}", "\"", "\\", ",", ":", "null", "-0",
                                    "\"x\": 1,", "1e308", "0.5", "\"version\": 2,", "4097", "\xff"};
    const char *seeds[2];
    size_t seed_len[2];
    cu_error err = {0};
    char *single = cu_read_file(CUMULUS_SOURCE_DIR "/assets/scenes/single_cloud.json", &seed_len[0], 0, &err);
    CHECK(single != NULL);
    if (!single) return;
    seeds[0] = single;
    seeds[1] = cu_scene_default_text();
    seed_len[1] = strlen(seeds[1]);
    uint32_t x = 12345;
    int loaded = 0, refused = 0;
    char *buf = malloc(seed_len[1] + 64);
    cu_log_set_level(CU_LOG_ERROR); /* unknown-key warnings are expected by the thousand */
    for (int it = 0; it < 2400; it++) {
        int which = it % 8 == 7 ? 1 : 0;
        size_t len = seed_len[which];
        memcpy(buf, seeds[which], len);
        x = x * 1664525u + 1013904223u;
        size_t at = (x >> 8) % len;
        x = x * 1664525u + 1013904223u;
        switch ((x >> 16) % 4) {
        case 0: buf[at] = (char)(x >> 24); break;
        case 1: len = at; break;
        case 2: {
            const char *ins = inserts[(x >> 20) % (sizeof inserts / sizeof inserts[0])];
            size_t il = strlen(ins);
            memmove(buf + at + il, buf + at, len - at);
            memcpy(buf + at, ins, il);
            len += il;
            break;
        }
        default: memmove(buf + at, buf + at + 1, len - at - 1); len--; break;
        }
        cu_scene s;
        cu_status st = cu_scene_load_memory(&s, buf, len, "m.json", &err);
        CHECK_MSG(st == 0 || st == CU_EXIT_INPUT, "iteration %d: status %d: %s", it, st, err.msg);
        if (st == 0) {
            loaded++;
            char *t1 = cu_scene_to_json(&s);
            cu_scene r;
            CHECK_MSG(cu_scene_load_memory(&r, t1, strlen(t1), "t1", &err) == 0, "iteration %d: %s", it, err.msg);
            char *t2 = cu_scene_to_json(&r);
            CHECK_MSG(t2 && strcmp(t1, t2) == 0, "iteration %d: not a fixed point", it);
            free(t1);
            free(t2);
            cu_scene_free(&r);
            cu_scene_free(&s);
        } else {
            refused++;
            CHECK_MSG(has_position_prefix(err.msg, "m.json"), "iteration %d: no position in \"%s\"", it, err.msg);
        }
    }
    cu_log_set_level(CU_LOG_INFO);
    CHECK(loaded > 100 && refused > 100);
    free(buf);
    free(single);
}

/* The default scene is what `cumulus` shows with no files: cumulus-shaped clouds (flat bases at
 * 1200–1800 m, 300–1200 m across, taller in the middle than at the base) and a camera above the
 * terrain (a change of the terrain generator that buried it would show here) with most clouds in
 * its view. */
TEST(scene, default_scene_is_plausible) {
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_default(&s, &err), 0);
    for (int i = 0; i < s.cloud_count; i++) {
        const cu_cloud_desc *c = &s.clouds[i];
        double lo[3] = {1e30, 1e30, 1e30}, hi[3] = {-1e30, -1e30, -1e30};
        for (int k = 0; k < c->ellipsoid_count; k++)
            for (int a = 0; a < 3; a++) {
                double l = c->ellipsoids[k].center[a] - c->ellipsoids[k].radii[a];
                double h = c->ellipsoids[k].center[a] + c->ellipsoids[k].radii[a];
                if (l < lo[a]) lo[a] = l;
                if (h > hi[a]) hi[a] = h;
            }
        double across = fmax(hi[0] - lo[0], hi[2] - lo[2]);
        double base = c->position[1] + lo[1];
        CHECK_MSG(across >= 300 && across <= 1200, "%s: %g m across", c->name, across);
        CHECK_MSG(base >= 1200 && base <= 1800, "%s: base at %g m", c->name, base);
        CHECK_MSG(hi[1] > -lo[1], "%s: not dome-topped (top %g, bottom %g)", c->name, hi[1], lo[1]);
    }
    cu_heightfield hf;
    CHECK_EQ_INT(cu_terrain_generate(&s.terrain, &hf, &err), 0);
    double ground = cu_heightfield_height(&hf, s.camera.eye[0], s.camera.eye[2]);
    CHECK_MSG(s.camera.eye[1] > ground + 0.5 && s.camera.eye[1] < ground + 1000, "eye %g m, ground %g m",
              s.camera.eye[1], ground);
    int seen = 0;
    double lx = s.camera.look[0] - s.camera.eye[0], ly = s.camera.look[1] - s.camera.eye[1],
           lz = s.camera.look[2] - s.camera.eye[2], ll = sqrt(lx * lx + ly * ly + lz * lz);
    for (int i = 0; i < s.cloud_count; i++) {
        double cx = s.clouds[i].position[0] - s.camera.eye[0], cy = s.clouds[i].position[1] - s.camera.eye[1],
               cz = s.clouds[i].position[2] - s.camera.eye[2], cl = sqrt(cx * cx + cy * cy + cz * cz);
        if ((lx * cx + ly * cy + lz * cz) / (ll * cl) > cos(0.5 * s.camera.fov * M_PI / 180.0)) seen++;
    }
    CHECK_MSG(seen * 2 > s.cloud_count, "%d of %d clouds within the camera's field of view", seen, s.cloud_count);
    cu_heightfield_free(&hf);
    cu_scene_free(&s);
}
