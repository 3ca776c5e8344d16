/* test_fields.c — cloud fields (docs/scene.md "Cloud fields", docs/plan.md "Shares and cloud
 * fields"): expansion at load is deterministic and seeded, count and coverage are honoured, the
 * centres stay in the area and on the shared heights of the band, the plan counts the shares,
 * bad fields fail with exit 2 at file:line:col, and the canonical save keeps the field. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/log.h"
#include "plan/plan.h"
#include "scene/scene.h"
#include "tests/test.h"

/* A scene whose line 7 is FIELD (4 spaces in), so positions inside it are known. */
static char *scene_text(const char *sun, const char *field) {
    static const char fmt[] =
        "{\n"
        "  \"version\": 1,\n"
        "  \"sun\": {\"direction\": [%s]},\n"
        "  \"bake\": {\"views\": 8, \"resolution\": 64, \"voxels\": 24, \"orders\": 1},\n"
        "  \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], \"ellipsoids\": [{\"radii\": [300, 150, 200]}]}],\n"
        "  \"fields\": [\n"
        "    %s\n"
        "  ],\n"
        "  \"camera\": {\"eye\": [-5000, 300, 0], \"look\": [0, 1500, 0]}\n"
        "}\n";
    size_t n = strlen(fmt) + strlen(sun) + strlen(field) + 1;
    char *t = malloc(n);
    snprintf(t, n, fmt, sun, field);
    return t;
}

static const char *SUN = "0.8, 0.36, 0.48";
#define INLINE_B                                                                                                    \
    "\"clouds\": [{\"name\": \"b\", \"position\": [0, 0, 0], \"yaw\": 30, \"ellipsoids\": [{\"radii\": [200, 100, " \
    "200]}, {\"center\": [150, 0, 0], \"radii\": [150, 120, 150]}]}]"

static cu_status load(cu_scene *s, const char *sun, const char *field, cu_error *err) {
    char *t = scene_text(sun, field);
    cu_test_capture_begin();
    cu_status st = cu_scene_load_memory(s, t, strlen(t), "f.json", err);
    cu_test_capture_end();
    free(t);
    return st;
}

static int field_clouds(const cu_scene *s, int k) {
    int n = 0;
    for (int i = 0; i < s->cloud_count; i++) n += s->clouds[i].field == k + 1;
    return n;
}

TEST(fields, expansion_is_deterministic_and_seeded) {
    const char *f = "{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], " INLINE_B
                    ", \"seed\": 5, \"count\": 40, \"area\": {\"min\": [-4000, -4000], \"max\": [4000, 4000]}, "
                    "\"altitude\": [1400, 1800], \"heights\": 2, \"yaws\": 3}";
    cu_scene a, b;
    cu_error err = {0};
    CHECK_EQ_INT(load(&a, SUN, f, &err), 0);
    CHECK_EQ_INT(load(&b, SUN, f, &err), 0);
    CHECK_EQ_INT(a.cloud_count, 41);
    CHECK_EQ_INT(b.cloud_count, 41);
    for (int i = 0; i < a.cloud_count && i < b.cloud_count; i++) {
        CHECK_STR(a.clouds[i].name, b.clouds[i].name);
        CHECK(memcmp(a.clouds[i].position, b.clouds[i].position, sizeof a.clouds[i].position) == 0);
        CHECK(a.clouds[i].yaw == b.clouds[i].yaw);
        CHECK_EQ_INT(a.clouds[i].ellipsoid_count, b.clouds[i].ellipsoid_count);
    }
    /* the same on every machine: the integer RNG (engine/core/rng.h) and exact conversions give
     * this centre and yaw (taken once from a run with %.17g) */
    CHECK_STR(a.clouds[1].name, "sky-0000");
    CHECK_MSG(a.clouds[1].position[0] == 2956.3263308924361 && a.clouds[1].position[1] == 1400 &&
                  a.clouds[1].position[2] == -236.11002132636395 && a.clouds[1].yaw == 120,
              "sky-0000 at %.17g %.17g %.17g yaw %.17g", a.clouds[1].position[0], a.clouds[1].position[1],
              a.clouds[1].position[2], a.clouds[1].yaw);
    /* another seed moves the clouds */
    char *g = strdup(f), *p = strstr(g, "\"seed\": 5");
    p[8] = '6';
    cu_scene c;
    CHECK_EQ_INT(load(&c, SUN, g, &err), 0);
    int moved = 0;
    for (int i = 1; i < c.cloud_count; i++) moved += c.clouds[i].position[0] != a.clouds[i].position[0];
    CHECK_MSG(moved > 30, "%d of 40 clouds moved with another seed", moved);
    /* a larger count keeps the first clouds where they were */
    char *h = strdup(f);
    p = strstr(h, "\"count\": 40");
    memcpy(p, "\"count\": 90", 11);
    cu_scene d;
    CHECK_EQ_INT(load(&d, SUN, h, &err), 0);
    CHECK_EQ_INT(field_clouds(&d, 0), 90);
    for (int i = 0; i < a.cloud_count; i++) CHECK(memcmp(a.clouds[i].position, d.clouds[i].position, 24) == 0);
    free(g);
    free(h);
    cu_scene_free(&a);
    cu_scene_free(&b);
    cu_scene_free(&c);
    cu_scene_free(&d);
}

TEST(fields, count_area_and_altitude_respected) {
    const char *f = "{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], " INLINE_B
                    ", \"seed\": 9, \"count\": 300, \"area\": {\"min\": [-6000, 1000], \"max\": [2000, 9000]}, "
                    "\"altitude\": [1200, 2000], \"heights\": 3, \"yaws\": 4}";
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(load(&s, SUN, f, &err), 0);
    CHECK_EQ_INT(field_clouds(&s, 0), 300);
    CHECK_EQ_INT(cu_scene_authored_clouds(&s), 1);
    int at[3] = {0, 0, 0}, from_a = 0, yaw_steps[4] = {0, 0, 0, 0};
    for (int i = 0; i < s.cloud_count; i++) {
        const cu_cloud_desc *c = &s.clouds[i];
        if (!c->field) continue;
        char want[16];
        snprintf(want, sizeof want, "sky-%04d", i - 1);
        CHECK_STR(c->name, want);
        CHECK(c->position[0] >= -6000 && c->position[0] < 2000);
        CHECK(c->position[2] >= 1000 && c->position[2] < 9000);
        double y = c->position[1];
        int lv = y == 1200 ? 0 : y == 1600 ? 1 : y == 2000 ? 2 : -1;
        CHECK_MSG(lv >= 0, "%s at height %.17g: not one of the 3 shared heights", c->name, y);
        if (lv >= 0) at[lv]++;
        bool is_a = c->ellipsoid_count == 1;
        from_a += is_a;
        double base = is_a ? 0 : 30, dy = fmod(c->yaw - base + 720, 360);
        int st = (int)lround(dy / 90);
        CHECK_MSG(fabs(dy - 90 * st) < 1e-9, "%s yaw %g is not a step of 90 from %g", c->name, c->yaw, base);
        yaw_steps[st % 4]++;
    }
    for (int k = 0; k < 3; k++) CHECK_MSG(at[k] > 60, "height level %d holds %d clouds", k, at[k]);
    for (int k = 0; k < 4; k++) CHECK_MSG(yaw_steps[k] > 40, "yaw step %d holds %d clouds", k, yaw_steps[k]);
    CHECK_MSG(from_a > 100 && from_a < 200, "%d of 300 from template a", from_a);
    cu_scene_free(&s);
}

TEST(fields, coverage_honoured) {
    const char *f = "{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], " INLINE_B
                    ", \"coverage\": 0.25, \"area\": {\"min\": [-5000, -5000], \"max\": [5000, 5000]}, "
                    "\"altitude\": [1500, 1500]}";
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(load(&s, SUN, f, &err), 0);
    double sum = 0, largest = 0;
    for (int i = 0; i < s.cloud_count; i++)
        if (s.clouds[i].field) {
            double a = cu_cloud_footprint_area(&s.clouds[i]);
            sum += a;
            if (a > largest) largest = a;
        }
    double area = 1e8, cov = sum / area;
    printf("coverage 0.25: %d clouds cover %.4f\n", field_clouds(&s, 0), cov);
    CHECK_MSG(cov >= 0.25 && cov < 0.25 + largest / area, "coverage %.5f", cov);
    /* an ellipse's footprint is pi·rx·rz (sampling error under 1%) */
    CHECK_NEAR(cu_cloud_footprint_area(&s.clouds[0]), M_PI * 300 * 200, 0.01 * M_PI * 300 * 200);
    cu_scene_free(&s);
}

/* Loads a bad field: exit 2, "f.json:7:COL: " where COL is where `at` starts in the field text
 * (its first occurrence), and the message holds `what`. */
static void expect_bad(const char *field, const char *at, const char *what) {
    cu_scene s;
    cu_error err = {0};
    cu_status st = load(&s, SUN, field, &err);
    CHECK_EQ_INT(st, CU_EXIT_INPUT);
    const char *p = strstr(field, at);
    CHECK(p != NULL);
    char prefix[64];
    snprintf(prefix, sizeof prefix, "f.json:7:%d: ", p ? (int)(p - field) + 5 : 0);
    CHECK_MSG(strncmp(err.msg, prefix, strlen(prefix)) == 0, "\"%s\" does not start with \"%s\"", err.msg, prefix);
    CHECK_MSG(strstr(err.msg, what) != NULL, "\"%s\" lacks \"%s\"", err.msg, what);
    CHECK(s.cloud_count == 0 && s.clouds == NULL);
}

TEST(fields, bad_fields_fail_at_file_line_col) {
    expect_bad("{\"name\": \"sky\", \"templates\": [{\"cloud\": \"nope\"}], \"count\": 3, \"area\": {\"min\": [0, 0], "
               "\"max\": [10, 10]}, \"altitude\": [1, 2]}",
               "\"nope\"", "unknown template cloud \"nope\" (not a cloud of the scene) (fields[0].templates[0].cloud)");
    expect_bad("{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], \"count\": 3, \"area\": {\"min\": [0, 0], "
               "\"max\": [10, 0]}, \"altitude\": [1, 2]}",
               "{\"min\"", "empty area: max z (0) must be greater than min (0) (fields[0].area)");
    expect_bad("{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], \"count\": 10001, \"area\": {\"min\": [0, 0], "
               "\"max\": [10, 10]}, \"altitude\": [1, 2]}",
               "10001", "out of range [0, 10000] clouds (fields[0].count)");
    expect_bad("{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], \"coverage\": 1.5, \"area\": {\"min\": [0, 0], "
               "\"max\": [10, 10]}, \"altitude\": [1, 2]}",
               "1.5", "out of range [0, 1] (fields[0].coverage)");
    expect_bad("{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], \"count\": 2, \"coverage\": 0.5, \"area\": {\"min\": [0, 0], "
               "\"max\": [10, 10]}, \"altitude\": [1, 2]}",
               "0.5", "give count or coverage, not both (fields[0].coverage)");
    expect_bad("{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], \"area\": {\"min\": [0, 0], "
               "\"max\": [10, 10]}, \"altitude\": [1, 2]}",
               "{", "needs count > 0 or coverage in (0, 1] (fields[0])");
    expect_bad("{\"name\": \"sky\", \"count\": 2, \"area\": {\"min\": [0, 0], \"max\": [10, 10]}, \"altitude\": [1, 2]}", "{",
               "needs at least one template");
    expect_bad("{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], \"count\": 2, \"area\": {\"min\": [0, 0], "
               "\"max\": [10, 10]}, \"altitude\": [3, 2]}",
               "[3, 2]", "altitude [3, 2]: the first (lowest) must not exceed the second (fields[0].altitude)");
    /* more ellipsoids than the fields may make: 10000 copies of a 401-ellipsoid template */
    {
        char *fat = malloc(40000);
        int o = snprintf(fat, 40000, "{\"name\": \"sky\", \"count\": 10000, \"clouds\": [{\"name\": \"t\", \"position\": [0, 0, 0], "
                                     "\"ellipsoids\": [{\"radii\": [1, 1, 1]}");
        for (int e = 0; e < 400; e++) o += snprintf(fat + o, (size_t)(40000 - o), ", {\"radii\": [1, 1, 1]}");
        snprintf(fat + o, (size_t)(40000 - o), "]}], \"area\": {\"min\": [0, 0], \"max\": [10, 10]}, \"altitude\": [1, 2]}");
        expect_bad(fat, "10000", "more than 4000000 ellipsoids in all (the limit) (fields[0].count)");
        free(fat);
    }
    /* a coverage the cloud limit cannot reach */
    expect_bad("{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], \"coverage\": 1, \"area\": {\"min\": [-1e6, -1e6], "
               "\"max\": [1e6, 1e6]}, \"altitude\": [1, 2]}",
               "1,", "needs more than 10000 clouds");
}

TEST(fields, canonical_save_keeps_the_field) {
    const char *f = "{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], " INLINE_B
                    ", \"seed\": 3, \"count\": 25, \"area\": {\"min\": [-4000, -4000], \"max\": [4000, 4000]}, "
                    "\"altitude\": [1400, 1800], \"heights\": 2}";
    cu_scene s, t;
    cu_error err = {0};
    CHECK_EQ_INT(load(&s, SUN, f, &err), 0);
    char *j1 = cu_scene_to_json(&s);
    CHECK(j1 && strstr(j1, "\"fields\"") && !strstr(j1, "sky-0000"));
    CHECK_EQ_INT(cu_scene_load_memory(&t, j1, strlen(j1), "saved.json", &err), 0);
    CHECK_EQ_INT(t.cloud_count, s.cloud_count);
    for (int i = 0; i < s.cloud_count && i < t.cloud_count; i++) {
        CHECK_STR(s.clouds[i].name, t.clouds[i].name);
        CHECK(memcmp(s.clouds[i].position, t.clouds[i].position, 24) == 0);
        CHECK(s.clouds[i].field == t.clouds[i].field);
    }
    char *j2 = cu_scene_to_json(&t);
    CHECK(j2 && strcmp(j1, j2) == 0);
    /* re-expanding an expanded scene changes nothing */
    int bad, sub;
    char msg[200];
    CHECK(cu_scene_fields_expand(&t, &bad, &sub, msg, sizeof msg) == NULL);
    CHECK_EQ_INT(t.cloud_count, s.cloud_count);
    free(j1);
    free(j2);
    cu_scene_free(&s);
    cu_scene_free(&t);
}

TEST(fields, plan_counts_the_shares) {
    /* 2 templates x 2 heights x 3 yaws under a low sun: 12 sets at most, each drawn by many clouds */
    const char *f = "{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], " INLINE_B
                    ", \"seed\": 5, \"count\": 200, \"area\": {\"min\": [-4000, -4000], \"max\": [4000, 4000]}, "
                    "\"altitude\": [1400, 1800], \"heights\": 2, \"yaws\": 3}";
    for (int zen = 0; zen < 2; zen++) {
        cu_scene s;
        cu_error err = {0};
        CHECK_EQ_INT(load(&s, zen ? "0, 1, 0" : SUN, f, &err), 0);
        cu_plan p;
        CHECK_EQ_INT(cu_plan_make(&s, &(cu_plan_inputs){0}, &p, &err), 0);
        int sets = 0, shared = 0;
        for (int i = 1; i < s.cloud_count; i++) {
            if (p.clouds[i].source < 0 && p.clouds[i].products) sets++;
            else if (p.clouds[i].source >= 0) shared++;
        }
        /* the template 'a' at 1500 m is at neither level: its own set */
        int want = zen ? 4 : 12;
        CHECK_MSG(sets == want, "sun %d: %d sets (want %d)", zen, sets, want);
        CHECK_EQ_INT(sets + shared, 200);
        CHECK_EQ_INT(p.baked_sets, want + 1);
        char *js = cu_plan_to_json(&p, &s);
        char needle[64];
        snprintf(needle, sizeof needle, "\"sets\":\t%d", want);
        CHECK_MSG(js && strstr(js, "\"fields\"") && strstr(js, needle), "plan json lacks %s", needle);
        free(js);
        cu_plan_free(&p);
        cu_scene_free(&s);
    }
}
