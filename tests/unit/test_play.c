/* test_play.c — the playthrough runner and its script format (docs/playthrough.md), driven by a CPU test
 * double of the host interface (play.h): the double "renders" each cloud as a soft disc where a
 * pinhole camera projects its bounding sphere, and counts a pending bake per cloud after every
 * change, finishing one per step. That is enough to make every assertion pass and fail for a
 * reason: a cloud that jumps pops, a golden that was tampered with differs, a bake that was not
 * waited for is still pending. The GL host is exercised by test_play_cli.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_model/cloud_model.h"
#include "core/cmath.h"
#include "core/util.h"
#include "playthrough/play.h"
#include "playthrough/script.h"
#include "tests/test.h"

/* ---- the CPU test double ---------------------------------------------------------------- */

typedef struct fake {
    cu_scene scene;
    bool clouds;       /* draws clouds */
    int pending;       /* bakes not done */
    int renders, steps;
    int clouds_drawn;
} fake;

static cu_status f_load(void *u, const cu_scene *s, cu_error *err) {
    fake *f = u;
    (void)err;
    CHECK(cu_reflect_copy(&cu_type_scene, &f->scene, s));
    f->pending = f->clouds ? 3 * s->cloud_count : 0;
    return 0;
}
static cu_status f_apply(void *u, const cu_play_script *s, const cu_play_step *st, cu_error *err) {
    fake *f = u;
    cu_status rc = cu_play_apply_action(&f->scene, s, st, err);
    if (!rc && f->clouds) f->pending = 3 * f->scene.cloud_count; /* everything rebakes, 3 steps per cloud */
    return rc;
}
static cu_status f_step(void *u, double dt, cu_error *err) {
    fake *f = u;
    (void)dt;
    (void)err;
    f->steps++;
    if (f->pending > 0) f->pending--;
    return 0;
}
static cu_status f_render(void *u, const cu_play_view *v, cu_play_frame *fr, cu_error *err) {
    fake *f = u;
    (void)err;
    f->renders++;
    cu_camera cam = cu_camera_look(cu_v3_from(v->eye), cu_v3_from(v->look), v->fov, v->width, v->height);
    double sky = cu_clamp(f->scene.sun.direction[1], 0, 1);
    f->clouds_drawn = 0;
    for (int y = 0; y < v->height; y++)
        for (int x = 0; x < v->width; x++) {
            uint8_t *p = fr->rgba8 + 4 * ((size_t)y * (size_t)v->width + (size_t)x);
            p[0] = (uint8_t)(60 + 100 * sky);
            p[1] = (uint8_t)(90 + 100 * sky);
            p[2] = (uint8_t)(140 + 100 * sky);
            p[3] = 255;
        }
    if (!f->clouds) return 0;
    for (int i = 0; i < f->scene.cloud_count; i++) {
        const cu_cloud_desc *c = &f->scene.clouds[i];
        cu_v3 d = cu_v3_sub(cu_v3_from(c->position), cam.eye);
        double z = cu_v3_dot(d, cam.fwd);
        if (z <= 1) continue;
        double rad = cu_cloud_bounding_radius(c);
        double sx = (cu_v3_dot(d, cam.right) / z / (cam.tan_half_fov * cam.aspect) + 1) * 0.5 * v->width;
        double sy = (1 - cu_v3_dot(d, cam.up) / z / cam.tan_half_fov) * 0.5 * v->height;
        double sr = rad / z / cam.tan_half_fov * 0.5 * v->height;
        f->clouds_drawn++;
        /* the brightness depends smoothly on the side it is seen from, as baked views do */
        double phi = atan2(-d.z, -d.x);
        double dens = cu_clamp(c->extinction * 60, 0, 1) * (0.75 + 0.25 * cos(phi));
        for (int y = 0; y < v->height; y++)
            for (int x = 0; x < v->width; x++) {
                double q = hypot(x + 0.5 - sx, y + 0.5 - sy) / sr;
                if (q >= 1) continue;
                double a = dens * (1 - q * q);
                uint8_t *p = fr->rgba8 + 4 * ((size_t)y * (size_t)v->width + (size_t)x);
                for (int k = 0; k < 3; k++) p[k] = (uint8_t)lround(p[k] * (1 - a) + 250 * a);
                if (fr->want_clouds) {
                    float *o = fr->clouds.rgba + 4 * ((size_t)y * (size_t)v->width + (size_t)x);
                    for (int k = 0; k < 3; k++) o[k] = (float)(o[k] * (1 - a) + a);
                    o[3] = (float)(o[3] * (1 - a) + a);
                }
            }
    }
    return 0;
}
static int f_metric(void *u, const char *name, double *v) {
    fake *f = u;
    if (!strcmp(name, "clouds_drawn")) {
        if (!f->clouds) return CU_PLAY_METRIC_UNAVAILABLE;
        *v = f->clouds_drawn;
        return CU_PLAY_METRIC_OK;
    }
    if (!strcmp(name, "renders")) {
        *v = f->renders;
        return CU_PLAY_METRIC_OK;
    }
    return CU_PLAY_METRIC_UNKNOWN;
}
static int f_pending(void *u) { return ((fake *)u)->pending; }
static bool f_avail(void *u, char *why, size_t cap) {
    fake *f = u;
    if (!f->clouds) snprintf(why, cap, "the test double was told not to draw clouds");
    return f->clouds;
}
static void f_unload(void *u) { cu_scene_free(&((fake *)u)->scene); }

static cu_play_host fake_host(fake *f) {
    return (cu_play_host){.user = f, .name = "fake", .load = f_load, .apply = f_apply, .step = f_step,
                          .render = f_render, .metric = f_metric, .bakes_pending = f_pending,
                          .clouds_available = f_avail, .unload = f_unload};
}

/* ---- helpers ------------------------------------------------------------------------------ */

#define SCENE CUMULUS_SOURCE_DIR "/assets/scenes/single_cloud.json"

static cu_status load(cu_play_script *s, const char *text, cu_error *err) {
    return cu_play_script_load_memory(s, text, strlen(text), "t.json", cu_test_tmpdir(), NULL, err);
}

/* Run text against a fake host; returns the exit code of cumulus play. */
static int run_text(const char *text, bool clouds, cu_play_report *r, cu_status *rc_out, cu_error *err, bool update) {
    cu_play_script s;
    cu_status rc = load(&s, text, err);
    if (rc) {
        if (rc_out) *rc_out = rc;
        memset(r, 0, sizeof *r);
        return rc;
    }
    fake f = {.clouds = clouds};
    cu_play_host h = fake_host(&f);
    cu_play_desc d = {.script = &s, .host = &h, .out_dir = cu_test_tmpdir(), .update_goldens = update};
    rc = cu_play_run(&d, r, err);
    if (rc_out) *rc_out = rc;
    cu_play_script_free(&s);
    return rc ? rc : cu_play_exit_code(r);
}

static const cu_play_item *item(const cu_play_report *r, const char *name) {
    for (int i = 0; i < r->count; i++)
        if (!strcmp(r->items[i].name, name)) return &r->items[i];
    return NULL;
}

/* ---- script format ------------------------------------------------------------------------ */

TEST(play_script, parses_a_full_script) {
    char text[4096];
    snprintf(text, sizeof text,
             "{\"version\": 1, \"name\": \"x\", \"scene\": \"%s\", \"step\": 0.5, \"size\": [64, 32],\n"
             " \"camera\": {\"keys\": [{\"t\": 0, \"eye\": [0,10,0], \"look\": [1,10,0]},\n"
             "                         {\"t\": 2, \"eye\": [10,10,0], \"look\": [11,10,0]}]},\n"
             " \"steps\": [\n"
             "  {\"t\": 0, \"do\": \"sun\", \"azimuth\": 90, \"elevation\": 30},\n"
             "  {\"t\": 0.5, \"do\": \"edit_cloud\", \"cloud\": \"a\", \"set\": {\"extinction\": 0.02}},\n"
             "  {\"t\": 1, \"name\": \"pop\", \"assert\": \"no_popping\", \"max_change\": 0.1},\n"
             "  {\"t\": 3, \"assert\": \"metric\", \"metric\": \"renders\", \"op\": \">=\", \"value\": 1}]}\n",
             SCENE);
    cu_play_script s;
    cu_error err = {0};
    CHECK_EQ_INT(load(&s, text, &err), 0);
    CHECK_MSG(!err.msg[0], "%s", err.msg);
    CHECK_EQ_INT(s.step_count, 4);
    CHECK_NEAR(s.duration, 3, 0);
    CHECK_EQ_INT(s.frames, 7);
    CHECK_EQ_INT(s.width, 64);
    CHECK_STR(s.steps[2].name, "pop");
    CHECK_STR(s.steps[3].name, "metric#3");
    CHECK_NEAR(s.steps[2].until, 3, 0); /* an interval without "until" runs to the end */
    CHECK_NEAR(s.steps[0].direction[1], 0.5, 1e-12);
    CHECK_NEAR(s.steps[0].direction[2], cos(30 * CU_DEG), 1e-12);
    CHECK(strstr(s.steps[1].where, "t.json:6:3") != NULL);
    cu_play_script_free(&s);
}

/* Each bad script fails with exit 2 and exactly this "file:line:col: message" prefix. */
TEST(play_script, errors_name_line_and_column) {
    static const struct { const char *text, *want; } cases[] = {
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [],}", "t.json:1:48: expected a \"key\""},
        {"{\"version\": 2, \"scene\": \"default\", \"steps\": []}", "t.json:1:13: script version 2 is not supported"},
        {"{\"version\": 1, \"scene\": \"default\", \"stepz\": []}", "t.json:1:1: missing \"steps\""},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [], \"x\": 1}", "t.json:1:49: unknown key \"x\" in the script"},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [\n  {\"t\": 0, \"do\": \"fly\"}]}",
         "t.json:2:18: unknown action \"fly\""},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [\n  {\"do\": \"sun\", \"elevation\": 5, \"azimuth\": 1}]}",
         "t.json:2:3: missing \"t\""},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [\n  {\"t\": 0, \"assert\": \"image\", \"golden\": \"g.png\", \"max\": 2}]}",
         "t.json:2:57: \"max\" = 2 is outside [0, 1]"},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [\n  {\"t\": 2, \"do\": \"wait_bakes\"},\n  {\"t\": 1, \"do\": \"wait_bakes\"}]}",
         "t.json:3:3: steps must be in time order"},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [\n  {\"t\": 0, \"do\": \"edit_cloud\", \"cloud\": \"a\",\n   \"set\": {\"extinction\": -1}}]}",
         "t.json:3:26: \"extinction\" = -1 is outside"},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [\n  {\"t\": 0, \"do\": \"edit_cloud\", \"cloud\": \"a\", \"set\": {\"colour\": 1}}]}",
         "t.json:2:54: cloud has no key \"colour\""},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [\n  {\"t\": 0, \"do\": \"add_cloud\", \"cloud\":\n    {\"name\": \"b\", \"ellipsoids\": [{\"radii\": [1, 0, 1]}]}}]}",
         "t.json:3:"},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [\n  {\"t\": 0, \"assert\": \"metric\", \"metric\": \"m\", \"op\": \"=\", \"value\": 1}]}",
         "t.json:2:53: \"op\" is one of"},
        {"{\"version\": 1, \"scene\": \"default\", \"camera\": {\"keys\": [{\"t\": 1, \"eye\": [0,0,0], \"look\": [1,0,0]},\n"
         " {\"t\": 1, \"eye\": [0,0,0], \"look\": [1,0,0]}]}, \"steps\": []}",
         "t.json:2:8: keyframe times must increase"},
        {"{\"version\": 1, \"scene\": \"default\", \"duration\": 1, \"steps\": [{\"t\": 2, \"do\": \"wait_bakes\"}]}",
         "t.json:1:1: step \"wait_bakes#0\" at t.json:1:61 is past the duration"},
        {"[1, 2", "t.json:1:6: unexpected end of file"},
        {"{\"a\": 1, \"a\": 2}", "t.json:1:10: duplicate key \"a\""},
        {"{\"version\": 1, \"scene\": \"default\", \"steps\": [{\"t\": 0, \"do\": \"wait_bakes\", \"assert\": \"bakes_done\"}]}",
         "t.json:1:46: a step has exactly one of"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        cu_play_script s;
        cu_error err = {0};
        cu_status st = load(&s, cases[i].text, &err);
        CHECK_MSG(st == CU_EXIT_INPUT, "case %zu: status %d (%s)", i, st, err.msg);
        CHECK_MSG(strncmp(err.msg, cases[i].want, strlen(cases[i].want)) == 0, "case %zu: got \"%s\", want \"%s...\"", i,
                  err.msg, cases[i].want);
        if (!st) cu_play_script_free(&s);
    }
}

TEST(play_script, camera_spline_passes_through_keys_and_is_smooth) {
    const char *text =
        "{\"version\": 1, \"scene\": \"default\", \"steps\": [], \"camera\": {\"keys\": [\n"
        " {\"t\": 0, \"eye\": [0, 100, 0], \"look\": [1000, 100, 0]},\n"
        " {\"t\": 1, \"eye\": [100, 150, 0], \"look\": [1000, 200, 0]},\n"
        " {\"t\": 3, \"eye\": [300, 100, 50], \"look\": [1000, 100, 300]},\n"
        " {\"t\": 4, \"eye\": [400, 100, 100], \"look\": [1000, 100, 0]}]}}";
    cu_play_script s;
    cu_error err = {0};
    CHECK_EQ_INT(load(&s, text, &err), 0);
    double e[3], l[3];
    for (int k = 0; k < s.key_count; k++) {
        cu_play_camera_at(&s, NULL, s.keys[k].t, e, l);
        for (int c = 0; c < 3; c++) {
            CHECK_NEAR(e[c], s.keys[k].eye[c], 1e-9);
            CHECK_NEAR(l[c], s.keys[k].look[c], 1e-9);
        }
    }
    /* C1 at the inner keys: one-sided difference quotients agree */
    for (int k = 1; k < 3; k++) {
        double h = 1e-6, a[3], b[3], m[3], dummy[3];
        cu_play_camera_at(&s, NULL, s.keys[k].t - h, a, dummy);
        cu_play_camera_at(&s, NULL, s.keys[k].t, m, dummy);
        cu_play_camera_at(&s, NULL, s.keys[k].t + h, b, dummy);
        for (int c = 0; c < 3; c++) CHECK_NEAR((m[c] - a[c]) / h, (b[c] - m[c]) / h, 1e-2);
    }
    /* clamped outside the keys */
    cu_play_camera_at(&s, NULL, 10, e, l);
    CHECK_NEAR(e[0], 400, 0);
    cu_play_script_free(&s);
}

TEST(play_script, orbit_is_an_exact_circle_about_the_cloud) {
    char text[1024];
    snprintf(text, sizeof text,
             "{\"version\": 1, \"scene\": \"%s\", \"steps\": [], \"camera\": {\"orbit\": {\"cloud\": \"a\", "
             "\"radius\": 3000, \"height\": 0, \"from\": 0, \"to\": 360, \"t0\": 0, \"t1\": 36}}}",
             SCENE);
    cu_play_script s;
    cu_error err = {0};
    CHECK_EQ_INT(load(&s, text, &err), 0);
    cu_scene sc;
    CHECK_EQ_INT(cu_play_script_load_scene(&s, &sc, &err), 0);
    for (int i = 0; i <= 36; i++) {
        double e[3], l[3];
        cu_play_camera_at(&s, &sc, i, e, l);
        CHECK_NEAR(hypot(e[0] - sc.clouds[0].position[0], e[2] - sc.clouds[0].position[2]), 3000, 1e-6);
        double phi = fmod(atan2(e[2], e[0]) / CU_DEG + 360, 360);
        CHECK_NEAR(fmin(fabs(phi - fmod(i * 10.0, 360)), 360 - fabs(phi - fmod(i * 10.0, 360))), 0, 1e-9);
        CHECK_NEAR(l[1], sc.clouds[0].position[1], 0);
    }
    CHECK_EQ_INT(s.frames, (int)floor(36 / (1.0 / 30.0) + 1e-9) + 1);
    cu_scene_free(&sc);
    cu_play_script_free(&s);
}

TEST(play_script, actions_edit_the_scene) {
    char text[2048];
    snprintf(text, sizeof text,
             "{\"version\": 1, \"scene\": \"%s\", \"step\": 1, \"steps\": [\n"
             " {\"t\": 0, \"do\": \"move_cloud\", \"cloud\": \"a\", \"by\": [10, 0, 0]},\n"
             " {\"t\": 0, \"do\": \"add_cloud\", \"cloud\": {\"name\": \"b\", \"position\": [5, 1000, 5],\n"
             "   \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [100, 50, 80]}]}},\n"
             " {\"t\": 0, \"do\": \"edit_cloud\", \"cloud\": \"b\", \"set\": {\"albedo\": 0.5},\n"
             "   \"ellipsoid\": 0, \"ellipsoid_set\": {\"radii\": [200, 60, 90]}},\n"
             " {\"t\": 0, \"do\": \"bake_setting\", \"set\": {\"views\": 8, \"phase\": {\"model\": \"isotropic\"}}},\n"
             " {\"t\": 0, \"do\": \"remove_cloud\", \"cloud\": \"a\"},\n"
             " {\"t\": 0, \"do\": \"remove_cloud\", \"cloud\": \"a\"}]}",
             SCENE);
    cu_play_script s;
    cu_error err = {0};
    CHECK_EQ_INT(load(&s, text, &err), 0);
    CHECK_MSG(!err.msg[0], "%s", err.msg);
    cu_scene sc;
    CHECK_EQ_INT(cu_play_script_load_scene(&s, &sc, &err), 0);
    double x0 = sc.clouds[0].position[0];
    for (int i = 0; i < 5; i++) CHECK_EQ_INT(cu_play_apply_action(&sc, &s, &s.steps[i], &err), 0);
    CHECK_EQ_INT(sc.cloud_count, 1);
    CHECK_STR(sc.clouds[0].name, "b");
    CHECK_NEAR(sc.clouds[0].albedo, 0.5, 0);
    CHECK_NEAR(sc.clouds[0].ellipsoids[0].radii[0], 200, 0);
    CHECK_NEAR(sc.clouds[0].extinction, 0.01, 1e-12); /* the scene loader's default */
    CHECK_EQ_INT(cu_scene_cloud_bake(&sc, 0).views, 8);
    CHECK_EQ_INT(cu_scene_cloud_bake(&sc, 0).phase.model, CU_PHASE_ISOTROPIC);
    (void)x0;
    /* the second remove names a cloud that is gone: exit 2 at the step's position */
    CHECK_EQ_INT(cu_play_apply_action(&sc, &s, &s.steps[5], &err), CU_EXIT_INPUT);
    CHECK_MSG(strstr(err.msg, "t.json:9:2: step \"remove_cloud#5\" (remove_cloud): the scene has no cloud \"a\"") != NULL,
              "%s", err.msg);
    cu_scene_free(&sc);
    cu_play_script_free(&s);
}

/* ---- the runner ----------------------------------------------------------------------------- */

static void orbit_script(char *buf, size_t cap, const char *extra_steps) {
    snprintf(buf, cap,
             "{\"version\": 1, \"name\": \"orbit\", \"scene\": \"%s\", \"step\": 0.25, \"size\": [96, 64], \"fov\": 50,\n"
             " \"camera\": {\"orbit\": {\"cloud\": \"a\", \"radius\": 3000, \"height\": 200, \"t0\": 0, \"t1\": 9}},\n"
             " \"steps\": [\n"
             "  {\"t\": 0, \"name\": \"smooth\", \"assert\": \"no_popping\", \"max_change\": 0.05, \"max_ratio\": 3},\n"
             "  {\"t\": 0, \"name\": \"fast\", \"assert\": \"frame_time\", \"max_ms\": 5000},\n"
             "  {\"t\": 0.5, \"name\": \"baked\", \"assert\": \"bakes_done\"},\n"
             "  {\"t\": 1, \"name\": \"drawn\", \"assert\": \"metric\", \"metric\": \"clouds_drawn\", \"op\": \"==\", \"value\": 1},\n"
             "  {\"t\": 2, \"do\": \"screenshot\", \"file\": \"orbit_2s\"},\n"
             "  {\"t\": 2, \"name\": \"golden\", \"assert\": \"image\", \"golden\": \"orbit_golden.png\", \"metric\": \"psnr\", \"min\": 40}\n"
             "  %s]}\n",
             SCENE, extra_steps);
}

TEST(play_run, a_good_script_passes_and_writes_junit) {
    char text[4096];
    orbit_script(text, sizeof text, "");
    cu_play_report r;
    cu_error err = {0};
    CHECK_EQ_INT(run_text(text, true, &r, NULL, &err, true), 0); /* writes the golden */
    cu_play_report_free(&r);
    CHECK_EQ_INT(run_text(text, true, &r, NULL, &err, false), 0);
    CHECK_EQ_INT(r.count, 5);
    CHECK_EQ_INT(r.passed, 5);
    CHECK_EQ_INT(r.frames, 37);
    const cu_play_item *g = item(&r, "golden");
    CHECK(g && isinf(g->measured)); /* identical frames */
    const cu_play_item *p = item(&r, "smooth");
    CHECK(p && p->measured > 0 && p->measured < 0.05);
    char path[600];
    cu_path_join(path, sizeof path, cu_test_tmpdir(), "orbit_2s.png");
    CHECK(cu_file_exists(path));
    cu_path_join(path, sizeof path, cu_test_tmpdir(), "junit.xml");
    CHECK_EQ_INT(cu_play_write_junit(&r, path, &err), 0);
    size_t n = 0;
    char *x = cu_read_file(path, &n, 1 << 20, &err);
    CHECK(x && strstr(x, "<testsuite name=\"orbit\" tests=\"5\" failures=\"0\""));
    CHECK(x && strstr(x, "<testcase classname=\"play.orbit\" name=\"smooth\""));
    free(x);
    char sum[1024];
    cu_play_summary(&r, sum, sizeof sum);
    CHECK(strstr(sum, "play: orbit: 5 passed, 0 failed, 0 unavailable; 37 frames") == sum);
    cu_play_report_free(&r);
}

TEST(play_run, a_forced_pop_fails_naming_the_step) {
    char text[4096];
    orbit_script(text, sizeof text, ",{\"t\": 4, \"do\": \"edit_cloud\", \"cloud\": \"a\", \"set\": {\"extinction\": 0.004}}");
    cu_play_report r;
    cu_error err = {0};
    CHECK_EQ_INT(run_text(text, true, &r, NULL, &err, true), 1);
    const cu_play_item *p = item(&r, "smooth");
    CHECK(p && p->outcome == CU_PLAY_FAILED);
    CHECK_NEAR(p ? p->at_t : -1, 4, 1e-9); /* the pop is the pair ending at the jump */
    CHECK_MSG(p && strstr(p->message, "step 'smooth' (no_popping) at t.json:4:3") == p->message, "%s", p ? p->message : "");
    CHECK_MSG(p && strstr(p->message, "measured largest"), "%s", p ? p->message : "");
    CHECK_EQ_INT(r.failed, 1);
    cu_play_report_free(&r);
}

TEST(play_run, a_broken_golden_fails_naming_the_step) {
    char text[4096];
    orbit_script(text, sizeof text, "");
    cu_play_report r;
    cu_error err = {0};
    CHECK_EQ_INT(run_text(text, true, &r, NULL, &err, true), 0);
    cu_play_report_free(&r);
    /* break the golden: a dark square where the cloud is */
    char path[600];
    cu_path_join(path, sizeof path, cu_test_tmpdir(), "orbit_golden.png");
    cu_image img;
    CHECK_EQ_INT(cu_image_read_png(&img, path, &err), 0);
    for (int y = 10; y < 50; y++)
        for (int x = 20; x < 70; x++)
            for (int c = 0; c < 3; c++) img.rgba[4 * (y * img.width + x) + c] = 0;
    CHECK_EQ_INT(cu_image_write_png(&img, path, &err), 0);
    cu_image_free(&img);
    CHECK_EQ_INT(run_text(text, true, &r, NULL, &err, false), 1);
    const cu_play_item *g = item(&r, "golden");
    CHECK(g && g->outcome == CU_PLAY_FAILED && g->measured < 40);
    CHECK_MSG(g && strstr(g->message, "step 'golden' (image) at t.json:9:3, t=2.000 s: FAILED: expected PSNR >= 40.00 dB"),
              "%s", g ? g->message : "");
    CHECK_EQ_INT(r.failed, 1);
    CHECK_EQ_INT(r.passed, 4);
    cu_play_report_free(&r);
}

TEST(play_run, clouds_unavailable_is_reported_not_passed) {
    char text[4096];
    orbit_script(text, sizeof text, "");
    cu_play_report r;
    cu_error err = {0};
    CHECK_EQ_INT(run_text(text, false, &r, NULL, &err, false), 1);
    CHECK_EQ_INT(r.unavailable, 4); /* no_popping, bakes_done, metric on clouds, golden with clouds */
    CHECK_EQ_INT(r.passed, 1);      /* frame_time needs no clouds */
    const cu_play_item *p = item(&r, "smooth");
    CHECK(p && p->outcome == CU_PLAY_UNAVAILABLE && strstr(p->message, "clouds not available"));
    char sum[1024];
    cu_play_summary(&r, sum, sizeof sum);
    CHECK_MSG(strstr(sum, "only unavailable assertions failed — clouds not available: the test double"), "%s", sum);
    cu_play_report_free(&r);
}

TEST(play_run, wait_bakes_holds_the_clock_and_bakes_done_checks) {
    char text[2048];
    snprintf(text, sizeof text,
             "{\"version\": 1, \"scene\": \"%s\", \"step\": 0.1, \"size\": [32, 32], \"steps\": [\n"
             " {\"t\": 0.2, \"do\": \"edit_cloud\", \"cloud\": \"a\", \"set\": {\"extinction\": 0.012}},\n"
             " {\"t\": 0.2, \"name\": \"not_yet\", \"assert\": \"bakes_done\"},\n"
             " {\"t\": 0.3, \"do\": \"edit_cloud\", \"cloud\": \"a\", \"set\": {\"extinction\": 0.013}},\n"
             " {\"t\": 0.3, \"do\": \"wait_bakes\", \"timeout\": 10},\n"
             " {\"t\": 0.3, \"name\": \"rebaked\", \"assert\": \"bakes_done\"}]}",
             SCENE);
    cu_play_report r;
    cu_error err = {0};
    CHECK_EQ_INT(run_text(text, true, &r, NULL, &err, false), 1);
    const cu_play_item *a = item(&r, "not_yet"), *b = item(&r, "rebaked");
    CHECK(a && a->outcome == CU_PLAY_FAILED);
    CHECK_MSG(a && strstr(a->message, "expected 0 pending bakes, measured 2"), "%s", a ? a->message : "");
    CHECK(b && b->outcome == CU_PLAY_PASSED);
    CHECK_EQ_INT(r.frames, 4);
    cu_play_report_free(&r);
}

TEST(play_run, unknown_cloud_at_run_time_is_exit_2) {
    char text[1024];
    snprintf(text, sizeof text,
             "{\"version\": 1, \"scene\": \"%s\", \"step\": 0.1, \"size\": [16, 16], \"steps\": [\n"
             " {\"t\": 0.1, \"do\": \"move_cloud\", \"cloud\": \"nope\", \"to\": [0, 1000, 0]}]}",
             SCENE);
    cu_play_report r;
    cu_error err = {0};
    cu_status rc = 0;
    CHECK_EQ_INT(run_text(text, true, &r, &rc, &err, false), CU_EXIT_INPUT);
    CHECK_MSG(strstr(err.msg, "t.json:2:2: step \"move_cloud#0\" (move_cloud): the scene has no cloud \"nope\""), "%s", err.msg);
    cu_play_report_free(&r);
}

TEST(play_run, unknown_metric_fails) {
    char text[1024];
    snprintf(text, sizeof text,
             "{\"version\": 1, \"scene\": \"%s\", \"step\": 0.1, \"size\": [16, 16], \"steps\": [\n"
             " {\"t\": 0, \"name\": \"m\", \"assert\": \"metric\", \"metric\": \"warp_factor\", \"op\": \"<\", \"value\": 9}]}",
             SCENE);
    cu_play_report r;
    cu_error err = {0};
    CHECK_EQ_INT(run_text(text, true, &r, NULL, &err, false), 1);
    const cu_play_item *m = item(&r, "m");
    CHECK(m && strstr(m->message, "the host (fake) has no metric \"warp_factor\""));
    cu_play_report_free(&r);
}

TEST(play_metrics, mae_psnr_and_cloud_change) {
    uint8_t a[16] = {0, 0, 0, 255, 255, 255, 255, 255, 10, 20, 30, 255, 0, 0, 0, 0};
    uint8_t b[16];
    memcpy(b, a, sizeof b);
    CHECK_NEAR(cu_play_image_mae(a, b, 2, 2), 0, 0);
    CHECK(isinf(cu_play_image_psnr(a, b, 2, 2)));
    b[0] = 51; /* one channel of one pixel off by 51/255 = 0.2 */
    CHECK_NEAR(cu_play_image_mae(a, b, 2, 2), 0.2 / 12, 1e-12);
    CHECK_NEAR(cu_play_image_psnr(a, b, 2, 2), 10 * log10(12 / 0.04), 1e-9);
    cu_image x, y;
    cu_image_alloc(&x, 2, 1);
    cu_image_alloc(&y, 2, 1);
    long px = -1;
    CHECK_NEAR(cu_play_cloud_change(&x, &y, &px), 0, 0);
    CHECK_EQ_INT(px, 0);
    for (int c = 0; c < 4; c++) x.rgba[c] = 0.5f;
    CHECK_NEAR(cu_play_cloud_change(&x, &y, &px), 0.5, 1e-7); /* only the cloud pixel counts */
    CHECK_EQ_INT(px, 1);
    cu_image_free(&x);
    cu_image_free(&y);
}

/* Bad input never crashes: byte mutations of a valid script (with an add_cloud, sets and an
 * orbit) either load or fail with exit 2 and a "t.json:L:C:" position. Deterministic. */
TEST(play_script, survives_mutations) {
    char base[4096];
    snprintf(base, sizeof base,
             "{\"version\": 1, \"name\": \"m\", \"scene\": \"%s\", \"step\": 0.5, \"size\": [16, 16],\n"
             " \"camera\": {\"orbit\": {\"cloud\": \"a\", \"radius\": 3000, \"height\": 100}},\n"
             " \"steps\": [\n"
             "  {\"t\": 0, \"do\": \"add_cloud\", \"cloud\": {\"name\": \"b\", \"position\": [1, 2, 3],\n"
             "    \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [10, 20, 30]}]}},\n"
             "  {\"t\": 0, \"do\": \"edit_cloud\", \"cloud\": \"a\", \"set\": {\"albedo\": 0.5}, \"ellipsoid\": 0,\n"
             "   \"ellipsoid_set\": {\"radii\": [5, 5, 5]}},\n"
             "  {\"t\": 0.5, \"do\": \"bake_setting\", \"set\": {\"views\": 8, \"phase\": {\"g\": 0.5}}},\n"
             "  {\"t\": 1, \"assert\": \"no_popping\", \"max_ratio\": 3},\n"
             "  {\"t\": 1, \"assert\": \"metric\", \"metric\": \"x\", \"op\": \"<\", \"value\": 1}]}\n",
             SCENE);
    size_t n = strlen(base);
    uint64_t x = 0x9e3779b97f4a7c15ull;
    static const char alphabet[] = "{}[]\":,0123456789.-eE \nabtnu\\";
    int ok = 0, bad = 0;
    cu_log_set_level(CU_LOG_ERROR); /* unknown-key warnings of the scene loader */
    for (int it = 0; it < 3000; it++) {
        char m[4096];
        memcpy(m, base, n + 1);
        size_t len = n;
        int edits = 1 + (int)(it % 3);
        for (int e = 0; e < edits; e++) {
            x ^= x << 13, x ^= x >> 7, x ^= x << 17;
            size_t pos = (size_t)(x % len);
            int op = (int)((x >> 32) % 3);
            char ch = alphabet[(x >> 40) % (sizeof alphabet - 1)];
            if (op == 0) m[pos] = ch;
            else if (op == 1 && len > 1) {
                memmove(m + pos, m + pos + 1, len - pos);
                len--;
            } else if (len + 1 < sizeof m) {
                memmove(m + pos + 1, m + pos, len - pos + 1);
                m[pos] = ch;
                len++;
            }
        }
        cu_play_script s;
        cu_error err = {0};
        cu_status st = cu_play_script_load_memory(&s, m, len, "t.json", cu_test_tmpdir(), NULL, &err);
        if (st == 0) {
            ok++;
            cu_play_script_free(&s);
        } else {
            bad++;
            CHECK_MSG(st == CU_EXIT_INPUT && strncmp(err.msg, "t.json:", 7) == 0, "mutation %d: status %d, \"%s\"", it, st,
                      err.msg);
        }
    }
    cu_log_set_level(CU_LOG_INFO);
    CHECK(ok > 0 && bad > 0);
}
