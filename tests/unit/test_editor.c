/* test_editor.c — the editor core headless (docs/editor.md): every edit command's undo restores the
 * scene byte for byte (cu_scene_to_json) and redo restores the edited one; picking against yawed
 * ellipsoids; save/dirty; hot reload keeps the history of clouds unchanged on disk. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "editor/editor.h"
#include "solar/solar.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"bake\": {\"views\": 8, \"resolution\": 64, \"voxels\": 32},"
    " \"clouds\": ["
    "  {\"name\": \"a\", \"position\": [0, 1500, 0], \"ellipsoids\": ["
    "     {\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]},"
    "  {\"name\": \"b\", \"position\": [3000, 1800, 500], \"yaw\": 90, \"ellipsoids\": ["
    "     {\"center\": [500, 0, 0], \"radii\": [300, 200, 100], \"density_center\": 1, \"density_surface\": 0.2},"
    "     {\"center\": [0, 100, 0], \"radii\": [200, 200, 200], \"density_center\": 1, \"density_surface\": 0.2}]}"
    " ],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60, \"near\": 1, \"far\": 100000}}";

static void open_doc(cu_edoc *d) {
    cu_scene s;
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(&s, k_scene, strlen(k_scene), "test", &err);
    CHECK_MSG(st == 0, "load: %s", err.msg);
    cu_edoc_init(d, &s, NULL);
}

typedef bool (*op_fn)(cu_edoc *d);

static bool op_translate(cu_edoc *d) { return cu_edoc_translate(d, 250, 0, -125.5); }
static bool op_height(cu_edoc *d) { return cu_edoc_set_height(d, 2222); }
static bool op_rotate(cu_edoc *d) { return cu_edoc_rotate(d, 30); }
static bool op_scale(cu_edoc *d) { return cu_edoc_scale(d, 1.5); }
static bool op_dup(cu_edoc *d) { return cu_edoc_duplicate(d, (double[3]){500, 0, 0}); }
static bool op_delete(cu_edoc *d) { return cu_edoc_delete(d); }
static bool op_add(cu_edoc *d) { return cu_edoc_add(d, NULL, (double[3]){-2000, 1600, 0}); }
static bool op_ell_add(cu_edoc *d) {
    return cu_edoc_ellipsoid_add(d, 0, &(cu_ellipsoid){{100, 50, 0}, {150, 120, 130}, 1, 0.2});
}
static bool op_ell_remove(cu_edoc *d) { return cu_edoc_ellipsoid_remove(d, 1, 0); }
static bool op_ell_set(cu_edoc *d) {
    return cu_edoc_ellipsoid_set(d, 1, 1, (double[3]){10, 20, 30}, (double[3]){250, 260, 270});
}
static bool op_ell_field(cu_edoc *d) { return cu_edoc_ellipsoid_set_field(d, 1, 0, "center", 2, -75.5); }
static bool op_extinction(cu_edoc *d) { return cu_edoc_set_field(d, 0, "extinction", 0, 0.02); }
static bool op_albedo(cu_edoc *d) { return cu_edoc_set_field(d, 1, "albedo", 0, 0.9); }
static bool op_phase_g(cu_edoc *d) { return cu_edoc_set_field(d, 0, "phase.g", 0, 0.5); }
static bool op_cloud_bake(cu_edoc *d) { return cu_edoc_set_field(d, 1, "bake.views", 0, 16); }
static bool op_scene_bake(cu_edoc *d) { return cu_edoc_set_field(d, -1, "bake.resolution", 0, 96); }
static bool op_sun(cu_edoc *d) { return cu_edoc_set_sun(d, (double[3]){0, 1, 1}); }
static bool op_sun_time(cu_edoc *d) { return cu_edoc_set_sun_time(d, 17.25, 52, 100); }
static bool op_shadows(cu_edoc *d) { return cu_edoc_set_field(d, -1, "shadows", 0, 2); }

TEST(editor, every_op_undo_redo_round_trip_is_byte_identical) {
    struct { const char *name; op_fn fn; int select; } ops[] = {
        {"translate", op_translate, 3}, {"height", op_height, 1}, {"rotate", op_rotate, 3},
        {"scale", op_scale, 2},         {"duplicate", op_dup, 3}, {"delete", op_delete, 1},
        {"delete_both", op_delete, 3},  {"add", op_add, 0},       {"ellipsoid_add", op_ell_add, 0},
        {"ellipsoid_remove", op_ell_remove, 0}, {"ellipsoid_set", op_ell_set, 0}, {"ellipsoid_field", op_ell_field, 0},
        {"extinction", op_extinction, 0}, {"albedo", op_albedo, 0}, {"phase_g", op_phase_g, 0},
        {"cloud_bake", op_cloud_bake, 0}, {"scene_bake", op_scene_bake, 0}, {"sun", op_sun, 0},
        {"shadows", op_shadows, 0},     {"sun_time", op_sun_time, 0},
    };
    for (size_t k = 0; k < sizeof ops / sizeof ops[0]; k++) {
        cu_edoc d;
        open_doc(&d);
        if (ops[k].select & 1) cu_edoc_select(&d, 0, true);
        if (ops[k].select & 2) cu_edoc_select(&d, 1, true);
        char *orig = cu_scene_to_json(&d.scene);
        CHECK(!d.dirty);
        bool ok = ops[k].fn(&d);
        CHECK_MSG(ok, "%s: op refused", ops[k].name);
        char *edited = cu_scene_to_json(&d.scene);
        CHECK_MSG(strcmp(orig, edited) != 0, "%s: op changed nothing", ops[k].name);
        CHECK_MSG(d.dirty, "%s: not dirty", ops[k].name);
        CHECK(cu_edoc_undo(&d));
        char *undone = cu_scene_to_json(&d.scene);
        CHECK_MSG(!strcmp(orig, undone), "%s: undo differs from the original", ops[k].name);
        CHECK_MSG(!d.dirty, "%s: dirty after undo", ops[k].name);
        CHECK(cu_edoc_redo(&d));
        char *redone = cu_scene_to_json(&d.scene);
        CHECK_MSG(!strcmp(edited, redone), "%s: redo differs from the edit", ops[k].name);
        CHECK(!cu_edoc_redo(&d));
        /* the saved scene loads back and equals the edit */
        cu_scene back;
        cu_error err = {0};
        CHECK_MSG(cu_scene_load_memory(&back, redone, strlen(redone), "redo", &err) == 0, "%s: %s", ops[k].name,
                  err.msg);
        char *again = cu_scene_to_json(&back);
        CHECK_MSG(!strcmp(again, redone), "%s: reload of the edit differs", ops[k].name);
        free(again);
        cu_scene_free(&back);
        free(orig);
        free(edited);
        free(undone);
        free(redone);
        cu_edoc_free(&d);
    }
}

TEST(editor, op_values) {
    cu_edoc d;
    open_doc(&d);
    cu_edoc_select(&d, 0, false);
    CHECK(cu_edoc_translate(&d, 100, 0, 50));
    CHECK_NEAR(d.scene.clouds[0].position[0], 100, 1e-12);
    CHECK_NEAR(d.scene.clouds[0].position[1], 1500, 1e-12);
    CHECK_NEAR(d.scene.clouds[0].position[2], 50, 1e-12);
    CHECK(cu_edoc_scale(&d, 2));
    CHECK_NEAR(d.scene.clouds[0].ellipsoids[0].radii[0], 800, 1e-9);
    CHECK(cu_edoc_rotate(&d, 45));
    CHECK_NEAR(d.scene.clouds[0].yaw, 45, 1e-12);
    CHECK(cu_edoc_duplicate(&d, (double[3]){0, 0, 1000}));
    CHECK_EQ_INT(d.scene.cloud_count, 3);
    CHECK_STR(d.scene.clouds[2].name, "a_1");
    CHECK(cu_edoc_is_selected(&d, "a_1") && !cu_edoc_is_selected(&d, "a"));
    CHECK(cu_edoc_duplicate(&d, NULL));
    CHECK_STR(d.scene.clouds[3].name, "a_2");
    /* out of range: refused, no command */
    int n = d.cmd_count;
    CHECK(!cu_edoc_set_field(&d, 0, "albedo", 0, 2.0));
    CHECK(!cu_edoc_set_field(&d, 0, "no_such", 0, 1.0));
    CHECK(!cu_edoc_ellipsoid_remove(&d, 0, 0)); /* the last one */
    CHECK_EQ_INT(d.cmd_count, n);
    /* in range but against a rule across fields (cu_bake_settings_problem): refused, no command, the
     * cloud keeps inheriting; with ms_photons the same value is fine, and then photons cannot go */
    CHECK(!cu_edoc_set_field(&d, 0, "bake.orders", 0, 30));
    CHECK(!d.scene.clouds[0].has_bake);
    CHECK(!cu_edoc_set_field(&d, -1, "bake.orders", 0, 20));
    CHECK_EQ_INT(d.scene.bake.orders, 3);
    CHECK_EQ_INT(d.cmd_count, n);
    CHECK(cu_edoc_set_field(&d, -1, "bake.ms_photons", 0, 1000));
    CHECK(cu_edoc_set_field(&d, -1, "bake.orders", 0, 20));
    CHECK(!cu_edoc_set_field(&d, -1, "bake.ms_photons", 0, 0));
    CHECK_EQ_INT(d.scene.bake.ms_photons, 1000);
    CHECK(cu_edoc_undo(&d) && cu_edoc_undo(&d));
    CHECK_EQ_INT(d.scene.bake.orders, 3);
    CHECK_EQ_INT(d.scene.bake.ms_photons, 0);
    CHECK_EQ_INT(d.cmd_count, n + 2);
    /* a cloud's bake override starts from the scene's */
    CHECK(!d.scene.clouds[1].has_bake);
    CHECK(cu_edoc_set_field(&d, 1, "bake.views", 0, 16));
    CHECK(d.scene.clouds[1].has_bake);
    CHECK_EQ_INT(d.scene.clouds[1].bake.resolution, 64);
    CHECK_EQ_INT(d.scene.clouds[1].bake.views, 16);
    double v;
    CHECK(cu_edoc_get_field(&d, 1, "bake.views", 0, &v) && v == 16);
    /* the sun is normalised */
    CHECK(cu_edoc_set_sun(&d, (double[3]){0, 3, 4}));
    CHECK_NEAR(d.scene.sun.direction[2], 0.8, 1e-12);
    /* undo everything back to the original */
    while (cu_edoc_undo(&d)) {}
    CHECK(!d.dirty);
    CHECK_EQ_INT(d.scene.cloud_count, 2);
    cu_edoc_free(&d);
}

TEST(editor, drag_transaction_is_one_command) {
    cu_edoc d;
    open_doc(&d);
    cu_edoc_select(&d, 1, false);
    CHECK(cu_edoc_begin(&d));
    for (int k = 1; k <= 10; k++) cu_edoc_live_translate(&d, 10.0 * k, 0, 0);
    CHECK_NEAR(d.scene.clouds[1].position[0], 3100, 1e-9);
    CHECK(cu_edoc_commit(&d, "drag"));
    CHECK_EQ_INT(d.cmd_count, 1);
    /* an empty gesture makes no command */
    CHECK(cu_edoc_begin(&d));
    CHECK(!cu_edoc_commit(&d, "nothing"));
    CHECK_EQ_INT(d.cmd_count, 1);
    /* cancel restores */
    CHECK(cu_edoc_begin(&d));
    cu_edoc_live_rotate(&d, 20);
    cu_edoc_cancel(&d);
    CHECK_NEAR(d.scene.clouds[1].yaw, 90, 1e-12);
    CHECK(cu_edoc_undo(&d));
    CHECK_NEAR(d.scene.clouds[1].position[0], 3000, 1e-9);
    /* change notes: a move does not ask for a rebake, a scale does */
    cu_edoc_change ch[8];
    bool g, s;
    cu_edoc_drain_changes(&d, ch, 8, &g, &s);
    CHECK(cu_edoc_translate(&d, 1, 0, 0));
    int n = cu_edoc_drain_changes(&d, ch, 8, &g, &s);
    CHECK_EQ_INT(n, 1);
    CHECK(!ch[0].rebake && !g);
    CHECK(cu_edoc_scale(&d, 1.1));
    n = cu_edoc_drain_changes(&d, ch, 8, &g, &s);
    CHECK(n == 1 && ch[0].rebake);
    cu_edoc_free(&d);
}

TEST(editor, pick_nearest_yawed_ellipsoid) {
    cu_edoc d;
    open_doc(&d);
    /* a horizontal ray along +x at y = 1500 through a: hits a at x = -400 from x = -5000 */
    double t;
    int i = cu_edoc_pick(&d, (double[3]){-5000, 1500, 0}, (double[3]){1, 0, 0}, &t);
    CHECK_EQ_INT(i, 0);
    CHECK_NEAR(t, 4600, 1e-6);
    /* b is yawed 90°: its ellipsoid at object (500, 0, 0) sits at world (3000, 1800, 1000) with
     * radii (300, 200, 100) along object x → world z. A ray straight down at (3000, *, 1000 + 250)
     * hits it (world z half-axis 300); at x offset 150 it misses (world x half-axis 100). */
    i = cu_edoc_pick(&d, (double[3]){3000, 5000, 1250}, (double[3]){0, -1, 0}, &t);
    CHECK_EQ_INT(i, 1);
    i = cu_edoc_pick(&d, (double[3]){3150, 5000, 1000}, (double[3]){0, -1, 0}, &t);
    CHECK_EQ_INT(i, -1);
    /* nearest of two along one ray: from the far side of b toward a */
    i = cu_edoc_pick(&d, (double[3]){9000, 1500, 0}, (double[3]){-1, 0, 0}, &t);
    CHECK_EQ_INT(i, 0);
    i = cu_edoc_pick(&d, (double[3]){3000, 1900, 9000}, (double[3]){0, 0, -1}, &t);
    CHECK_EQ_INT(i, 1);
    /* the first ellipsoid (world z half-axis 300, 100 m above its centre of half-axis 200) is hit at
     * z = 1000 + 300·sqrt(0.75) before the second (sphere r 200 at z 500: z = 700) */
    CHECK_NEAR(t, 9000 - 1000 - 300 * sqrt(0.75), 1e-6);
    /* shift: multi-select toggles */
    cu_edoc_select(&d, 0, false);
    cu_edoc_select_toggle(&d, 1);
    CHECK_EQ_INT(d.sel_count, 2);
    cu_edoc_select_toggle(&d, 0);
    CHECK(d.sel_count == 1 && cu_edoc_is_selected(&d, "b"));
    CHECK_NEAR(cu_ray_plane_y((double[3]){0, 100, 0}, (double[3]){1, -1, 0}, 0), 100, 1e-12);
    cu_edoc_free(&d);
}

TEST(editor, save_is_atomic_schema_and_clears_dirty) {
    cu_edoc d;
    open_doc(&d);
    char path[1200];
    snprintf(path, sizeof path, "%s/edit_save.json", cu_test_tmpdir());
    cu_error err = {0};
    CHECK(cu_edoc_save(&d, NULL, &err) == CU_EXIT_INPUT); /* no path yet */
    cu_edoc_select(&d, 0, false);
    cu_edoc_translate(&d, 10, 0, 0);
    CHECK(d.dirty);
    CHECK_MSG(cu_edoc_save(&d, path, &err) == 0, "%s", err.msg);
    CHECK(!d.dirty);
    cu_scene s;
    CHECK_MSG(cu_scene_load_file(&s, path, &err) == 0, "%s", err.msg);
    CHECK_NEAR(s.clouds[0].position[0], 10, 1e-12);
    cu_scene_free(&s);
    /* undo after save: dirty again; redo: clean */
    cu_edoc_undo(&d);
    CHECK(d.dirty);
    cu_edoc_redo(&d);
    CHECK(!d.dirty);
    cu_edoc_free(&d);
}

TEST(editor, reload_keeps_history_of_unaffected_clouds) {
    cu_edoc d;
    open_doc(&d);
    char path[1200];
    snprintf(path, sizeof path, "%s/edit_reload.json", cu_test_tmpdir());
    cu_error err = {0};
    CHECK(cu_edoc_save(&d, path, &err) == 0);
    /* edits in the editor: move a, move b, scale a (unsaved) */
    cu_edoc_select(&d, 0, false);
    cu_edoc_translate(&d, 100, 0, 0);
    cu_edoc_select(&d, 1, false);
    cu_edoc_translate(&d, 0, 0, 200);
    cu_edoc_select(&d, 0, false);
    cu_edoc_scale(&d, 2);
    CHECK_EQ_INT(d.cmd_count, 3);
    /* someone else changes b's albedo in the file */
    cu_scene other;
    CHECK(cu_scene_load_file(&other, path, &err) == 0);
    other.clouds[1].albedo = 0.5;
    CHECK(cu_scene_save_file(&other, path, &err) == 0);
    cu_scene_free(&other);
    int changed = -1, dropped = -1;
    CHECK_MSG(cu_edoc_reload(&d, &changed, &dropped, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(changed, 1);
    CHECK_EQ_INT(dropped, 1);
    CHECK_EQ_INT(d.cmd_count, 2);
    /* b took the file's version (albedo 0.5, z back to 500); a kept the editor's edits */
    int b = cu_edoc_find(&d, "b"), a = cu_edoc_find(&d, "a");
    CHECK_NEAR(d.scene.clouds[b].albedo, 0.5, 1e-12);
    CHECK_NEAR(d.scene.clouds[b].position[2], 500, 1e-12);
    CHECK_NEAR(d.scene.clouds[a].position[0], 100, 1e-12);
    CHECK_NEAR(d.scene.clouds[a].ellipsoids[0].radii[0], 800, 1e-9);
    CHECK(d.dirty);
    /* a's history still undoes to the file state */
    CHECK(cu_edoc_undo(&d));
    CHECK(cu_edoc_undo(&d));
    CHECK(!cu_edoc_undo(&d));
    CHECK(!d.dirty);
    char *now = cu_scene_to_json(&d.scene);
    cu_scene disk;
    CHECK(cu_scene_load_file(&disk, path, &err) == 0);
    char *file = cu_scene_to_json(&disk);
    CHECK(!strcmp(now, file));
    free(now);
    free(file);
    cu_scene_free(&disk);
    /* a malformed file leaves everything as it was */
    FILE *f = fopen(path, "w");
    fputs("{ not json", f);
    fclose(f);
    CHECK(cu_edoc_redo(&d));
    CHECK(cu_edoc_reload(&d, &changed, &dropped, &err) == CU_EXIT_INPUT);
    CHECK(cu_edoc_can_redo(&d) && cu_edoc_can_undo(&d));
    cu_edoc_free(&d);
}

TEST(editor, reload_removed_and_added_clouds) {
    cu_edoc d;
    open_doc(&d);
    char path[1200];
    snprintf(path, sizeof path, "%s/edit_reload2.json", cu_test_tmpdir());
    cu_error err = {0};
    CHECK(cu_edoc_save(&d, path, &err) == 0);
    cu_edoc_select(&d, 1, false);
    cu_edoc_translate(&d, 5, 0, 0);
    cu_edoc_select(&d, 0, false);
    cu_edoc_translate(&d, 7, 0, 0);
    /* the file loses a and gains c */
    cu_scene o;
    CHECK(cu_scene_load_file(&o, path, &err) == 0);
    snprintf(o.clouds[0].name, sizeof o.clouds[0].name, "c");
    CHECK(cu_scene_save_file(&o, path, &err) == 0);
    cu_scene_free(&o);
    int changed, dropped;
    CHECK(cu_edoc_reload(&d, &changed, &dropped, &err) == 0);
    CHECK_EQ_INT(changed, 2);
    CHECK_EQ_INT(dropped, 1);
    CHECK(cu_edoc_find(&d, "a") < 0 && cu_edoc_find(&d, "c") >= 0);
    CHECK_EQ_INT(d.sel_count, 0); /* a was selected */
    CHECK_NEAR(d.scene.clouds[cu_edoc_find(&d, "b")].position[0], 3005, 1e-12);
    CHECK(cu_edoc_undo(&d));
    CHECK_NEAR(d.scene.clouds[cu_edoc_find(&d, "b")].position[0], 3000, 1e-12);
    cu_edoc_free(&d);
}

/* ---- controller, panel, input scripts (no GL) ---- */
#include "editor/controller.h"
#include "editor/input_script.h"

static void project_center(const cu_edapp *a, const double p[3], double *x, double *y) {
    /* inverse of cu_edapp_ray for a point: pixel of the direction eye → p */
    double eye[3], look[3], f[3], r[3], u[3];
    cu_edapp_view(a, eye, look);
    for (int k = 0; k < 3; k++) f[k] = look[k] - eye[k];
    double l = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    for (int k = 0; k < 3; k++) f[k] /= l;
    r[0] = -f[2]; r[1] = 0; r[2] = f[0]; /* f × (0,1,0) */
    l = sqrt(r[0] * r[0] + r[2] * r[2]);
    r[0] /= l; r[2] /= l;
    u[0] = r[1] * f[2] - r[2] * f[1]; u[1] = r[2] * f[0] - r[0] * f[2]; u[2] = r[0] * f[1] - r[1] * f[0];
    double d[3] = {p[0] - eye[0], p[1] - eye[1], p[2] - eye[2]};
    double zf = d[0] * f[0] + d[1] * f[1] + d[2] * f[2];
    double th = tan(a->fov * M_PI / 360), asp = (double)a->width / a->height;
    double nx = (d[0] * r[0] + d[1] * r[1] + d[2] * r[2]) / zf / (th * asp);
    double ny = (d[0] * u[0] + d[1] * u[1] + d[2] * u[2]) / zf / th;
    *x = (nx + 1) * a->width / 2;
    *y = (1 - ny) * a->height / 2;
}

static void ev(cu_edapp *a, int type, double x, double y, int key, int mods) {
    cu_edapp_event(a, &(cu_ed_event){.type = type, .x = x, .y = y, .key = key, .mods = mods});
}

TEST(editor_app, click_selects_drag_moves_keys_undo_redo) {
    cu_edoc d;
    open_doc(&d);
    cu_edapp a;
    cu_edapp_init(&a, &d, 1280, 720);
    /* look at b from above and the side */
    a.target[0] = 3000; a.target[1] = 1800; a.target[2] = 500;
    a.dist = 6000; a.yaw = 0.3; a.pitch = -0.5;
    double x, y, o[3], dir[3];
    project_center(&a, d.scene.clouds[1].position, &x, &y);
    cu_edapp_ray(&a, x, y, o, dir); /* the ray through that pixel passes the centre */
    double t = (d.scene.clouds[1].position[0] - o[0]) / dir[0];
    CHECK_NEAR(o[1] + t * dir[1], 1800, 1e-6);
    a.panel.row_count = 0; /* no panel rows: clicks reach the view */
    ev(&a, CU_ED_MOUSE_DOWN, x, y, 0, 0);
    CHECK(cu_edoc_is_selected(&d, "b") && d.sel_count == 1);
    CHECK_EQ_INT(a.tool, CU_TOOL_MOVE);
    ev(&a, CU_ED_MOUSE_MOVE, x + 100, y, 0, 0);
    ev(&a, CU_ED_MOUSE_UP, x + 100, y, 0, 0);
    CHECK_EQ_INT(d.cmd_count, 1);
    CHECK_NEAR(d.scene.clouds[1].position[1], 1800, 1e-9); /* ground plane: height kept */
    double moved = hypot(d.scene.clouds[1].position[0] - 3000, d.scene.clouds[1].position[2] - 500);
    CHECK_MSG(moved > 10, "moved %.3f m", moved);
    /* height with Alt: dragging up raises */
    project_center(&a, d.scene.clouds[1].position, &x, &y);
    ev(&a, CU_ED_MOUSE_DOWN, x, y, 0, CU_ED_MOD_ALT);
    CHECK_EQ_INT(a.tool, CU_TOOL_HEIGHT);
    ev(&a, CU_ED_MOUSE_MOVE, x, y - 50, 0, CU_ED_MOD_ALT);
    ev(&a, CU_ED_MOUSE_UP, x, y - 50, 0, CU_ED_MOD_ALT);
    CHECK(d.scene.clouds[1].position[1] > 1800);
    /* R: rotate by mouse x, Enter confirms; S then Esc cancels */
    ev(&a, CU_ED_KEY_DOWN, 0, 0, 'R', 0);
    ev(&a, CU_ED_MOUSE_MOVE, a.mx + 60, a.my, 0, 0);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ENTER, 0);
    CHECK_NEAR(d.scene.clouds[1].yaw, 120, 1e-9);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, 'S', 0);
    ev(&a, CU_ED_MOUSE_MOVE, a.mx + 100, a.my, 0, 0);
    CHECK(d.scene.clouds[1].ellipsoids[0].radii[0] > 300);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ESCAPE, 0);
    CHECK_NEAR(d.scene.clouds[1].ellipsoids[0].radii[0], 300, 1e-12);
    CHECK_EQ_INT(d.cmd_count, 3);
    CHECK(!a.quit);
    /* Ctrl+D, Delete, Ctrl+Z ×2 */
    ev(&a, CU_ED_KEY_DOWN, 0, 0, 'D', CU_ED_MOD_CTRL);
    CHECK_EQ_INT(d.scene.cloud_count, 3);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_DELETE, 0);
    CHECK_EQ_INT(d.scene.cloud_count, 2);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, 'Z', CU_ED_MOD_CTRL);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, 'Z', CU_ED_MOD_CTRL);
    CHECK_EQ_INT(d.scene.cloud_count, 2);
    CHECK_EQ_INT(d.cmd_top, 3);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, 'Z', CU_ED_MOD_CTRL | CU_ED_MOD_SHIFT);
    CHECK_EQ_INT(d.scene.cloud_count, 3);
    /* click on empty sky clears the selection; shift keeps it */
    CHECK_EQ_INT(d.sel_count, 0); /* delete cleared it, undo/redo do not restore it */
    cu_edoc_select(&d, 1, false);
    ev(&a, CU_ED_MOUSE_DOWN, 1270, 5, 0, CU_ED_MOD_SHIFT);
    ev(&a, CU_ED_MOUSE_UP, 1270, 5, 0, CU_ED_MOD_SHIFT);
    CHECK_EQ_INT(d.sel_count, 1);
    ev(&a, CU_ED_MOUSE_DOWN, 1270, 5, 0, 0);
    ev(&a, CU_ED_MOUSE_UP, 1270, 5, 0, 0);
    CHECK_EQ_INT(d.sel_count, 0);
    /* quit with unsaved changes asks first */
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ESCAPE, 0);
    CHECK(!a.quit && a.quit_armed_at > 0);
    CHECK(strstr(a.status, "UNSAVED") != NULL);
    cu_edapp_update(&a, 0.5);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ESCAPE, 0);
    CHECK(a.quit);
    /* F frames the selection: the target is its centre */
    cu_edoc_select(&d, 0, false);
    cu_edapp_frame_selection(&a);
    CHECK_NEAR(a.target[0], d.scene.clouds[0].position[0], 1e-9);
    cu_edoc_free(&d);
}

TEST(editor_app, panel_rows_come_from_reflection_and_buttons_edit) {
    cu_edoc d;
    open_doc(&d);
    cu_panel p;
    cu_edoc_select(&d, 0, false);
    cu_panel_build(&p, &d);
    /* every shown numeric field of cu_type_cloud is a row: find extinction and bake.views */
    int ext = -1, views = -1, g = -1;
    for (int r = 0; r < p.row_count; r++) {
        if (!strcmp(p.rows[r].path, "extinction")) ext = r;
        if (!strcmp(p.rows[r].path, "bake.views")) views = r;
        if (!strcmp(p.rows[r].path, "phase.g")) g = r;
    }
    CHECK(ext >= 0 && views >= 0 && g >= 0);
    float bx, by, bw, bh;
    CHECK(cu_panel_button(&p, ext, 1, &bx, &by, &bw, &bh));
    CHECK(cu_panel_contains(&p, bx + 1, by + 1));
    CHECK(cu_panel_click(&p, &d, bx + 1, by + 1));
    CHECK_NEAR(d.scene.clouds[0].extinction, 0.011, 1e-12);
    CHECK(cu_panel_button(&p, views, 0, &bx, &by, &bw, &bh));
    CHECK(cu_panel_click(&p, &d, bx + 1, by + 1));
    CHECK(d.scene.clouds[0].has_bake);
    CHECK_EQ_INT(d.scene.clouds[0].bake.views, 6); /* 8 − max(1, 8/4) */
    CHECK(cu_edoc_undo(&d) && cu_edoc_undo(&d));
    CHECK(!d.dirty);
    /* nothing selected: scene rows, the sun's azimuth button turns the sun */
    cu_edoc_select_clear(&d);
    cu_panel_build(&p, &d);
    CHECK_EQ_INT(p.rows[1].action, CU_PA_SUN_AZIMUTH);
    double before = atan2(d.scene.sun.direction[2], d.scene.sun.direction[0]);
    CHECK(cu_panel_button(&p, 1, 1, &bx, &by, &bw, &bh));
    CHECK(cu_panel_click(&p, &d, bx + 1, by + 1));
    CHECK_NEAR(atan2(d.scene.sun.direction[2], d.scene.sun.direction[0]) - before, 5 * M_PI / 180, 1e-9);
    cu_ovl o = {0};
    cu_panel_draw(&p, &o);
    CHECK(o.n > 100 && o.n % 3 == 0);
    cu_ovl_free(&o);
    cu_edoc_free(&d);
}

static int find_row(const cu_panel *p, int action, const char *path, int ell, int elem) {
    for (int r = 0; r < p->row_count; r++)
        if (p->rows[r].action == action && !strcmp(p->rows[r].path, path) && p->rows[r].ell == ell && p->rows[r].elem == elem)
            return r;
    return -1;
}

/* Scroll row r into view (the wheel, through the controller) and click its text. */
static void click_row_text(cu_edapp *a, int r) {
    float y;
    a->mx = a->panel.x + 20;
    a->my = a->panel.y + 20;
    for (int k = 0; k < 100 && !cu_panel_row_y(&a->panel, r, &y); k++) {
        cu_edapp_event(a, &(cu_ed_event){.type = CU_ED_SCROLL, .y = r < a->panel.scroll ? 1 : -1});
        cu_panel_build(&a->panel, a->doc);
    }
    CHECK(cu_panel_row_y(&a->panel, r, &y));
    ev(a, CU_ED_MOUSE_DOWN, a->panel.x + 30, y + 4, 0, 0);
    ev(a, CU_ED_MOUSE_UP, a->panel.x + 30, y + 4, 0, 0);
}

static void type_text(cu_edapp *a, const char *t) {
    for (; *t; t++) {
        /* the window sends the key and the character: the key must not reach the bindings */
        int key = *t >= 'a' && *t <= 'z' ? *t - 32 : *t;
        if ((key >= 'A' && key <= 'Z') || (key >= '0' && key <= '9')) ev(a, CU_ED_KEY_DOWN, 0, 0, key, 0);
        cu_edapp_event(a, &(cu_ed_event){.type = CU_ED_CHAR, .key = (unsigned char)*t});
        if ((key >= 'A' && key <= 'Z') || (key >= '0' && key <= '9')) ev(a, CU_ED_KEY_UP, 0, 0, key, 0);
    }
}

TEST(editor_app, panel_typed_values_ellipsoid_rows_and_scrolling) {
    cu_edoc d;
    open_doc(&d);
    cu_edapp a;
    cu_edapp_init(&a, &d, 1280, 720);
    cu_edoc_select(&d, 1, false);
    a.panel.view_h = 300; /* fewer rows fit than cloud b has (its fields, two ellipsoids) */
    cu_panel_build(&a.panel, &d);
    int vis = cu_panel_visible_rows(&a.panel);
    CHECK(vis > 5 && vis < a.panel.row_count);
    /* ellipsoid rows come from cu_type_ellipsoid: centre and radii, three scalars each */
    int cz = find_row(&a.panel, CU_PA_ELL_FIELD, "center", 1, 2), rx = find_row(&a.panel, CU_PA_ELL_FIELD, "radii", 0, 0);
    CHECK(cz >= 0 && rx >= 0 && find_row(&a.panel, CU_PA_ELL_FIELD, "density_surface", 1, 0) >= 0);
    CHECK(cz >= vis); /* below the fold at first */
    /* the wheel over the panel scrolls it (clamped); elsewhere it zooms */
    double dist = a.dist;
    a.mx = 20; a.my = 20;
    cu_edapp_event(&a, &(cu_ed_event){.type = CU_ED_SCROLL, .y = -100});
    CHECK_EQ_INT(a.panel.scroll, a.panel.row_count - vis);
    CHECK_NEAR(a.dist, dist, 0);
    cu_edapp_event(&a, &(cu_ed_event){.type = CU_ED_SCROLL, .y = 100});
    CHECK_EQ_INT(a.panel.scroll, 0);
    a.mx = 900; a.my = 400;
    cu_edapp_event(&a, &(cu_ed_event){.type = CU_ED_SCROLL, .y = 1});
    CHECK(a.dist < dist);
    float y;
    CHECK(!cu_panel_row_y(&a.panel, cz, &y));
    /* type ellipsoid 1's centre z: letters other than 'e' are dropped and reach no binding ('x'
     * would delete, 's' scale); Enter commits one undoable command */
    char *orig = cu_scene_to_json(&d.scene);
    click_row_text(&a, cz);
    CHECK(a.panel.editing);
    type_text(&a, "-3x2s5");
    CHECK_STR(a.panel.buf, "-325");
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_DELETE, 0); /* Backspace */
    type_text(&a, "0.5");
    CHECK_STR(a.panel.buf, "-320.5");
    CHECK_EQ_INT(d.scene.cloud_count, 2);
    CHECK_EQ_INT(a.tool, CU_TOOL_NONE);
    CHECK_EQ_INT(d.cmd_count, 0);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ENTER, 0);
    CHECK(!a.panel.editing);
    CHECK_EQ_INT(d.cmd_count, 1);
    CHECK_NEAR(d.scene.clouds[1].ellipsoids[1].center[2], -320.5, 0);
    CHECK(strstr(a.status, "center.z = -320.5") != NULL);
    cu_panel_build(&a.panel, &d);
    CHECK(strstr(a.panel.rows[cz].text, "-320.5") != NULL);
    char *edited = cu_scene_to_json(&d.scene);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, 'Z', CU_ED_MOD_CTRL);
    char *undone = cu_scene_to_json(&d.scene);
    CHECK(!strcmp(undone, orig));
    ev(&a, CU_ED_KEY_DOWN, 0, 0, 'Z', CU_ED_MOD_CTRL | CU_ED_MOD_SHIFT);
    char *redone = cu_scene_to_json(&d.scene);
    CHECK(!strcmp(redone, edited));
    char path[1200];
    snprintf(path, sizeof path, "%s/edit_typed.json", cu_test_tmpdir());
    cu_error err = {0};
    CHECK_MSG(cu_edoc_save(&d, path, &err) == 0, "%s", err.msg);
    cu_scene back;
    CHECK_MSG(cu_scene_load_file(&back, path, &err) == 0, "%s", err.msg);
    CHECK_NEAR(back.clouds[1].ellipsoids[1].center[2], -320.5, 0);
    cu_scene_free(&back);
    free(orig);
    free(edited);
    free(undone);
    free(redone);
    /* refusals: the status line says why, the value stays, typing goes on (Esc then cancels) */
    int n0 = d.cmd_count;
    click_row_text(&a, rx);
    type_text(&a, "0");
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ENTER, 0);
    CHECK(a.panel.editing && strstr(a.status, "outside [0.001,") != NULL);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_DELETE, 0);
    type_text(&a, "1e-");
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ENTER, 0);
    CHECK(a.panel.editing && strstr(a.status, "not a number") != NULL);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ESCAPE, 0);
    CHECK(!a.panel.editing && !a.quit && a.quit_armed_at == 0); /* Esc ended the typing only */
    CHECK(strstr(a.status, "not changed") != NULL);
    CHECK_NEAR(d.scene.clouds[1].ellipsoids[0].radii[0], 300, 0);
    int views = find_row(&a.panel, CU_PA_FIELD, "bake.views", 0, 0);
    CHECK(views >= 0);
    click_row_text(&a, views);
    type_text(&a, "2.5");
    ev(&a, CU_ED_KEY_DOWN, 0, 0, CU_ED_KEY_ENTER, 0);
    CHECK(strstr(a.status, "whole number") != NULL);
    /* a click on the view commits what was typed, as Enter would */
    cu_panel_backspace(&a.panel);
    cu_panel_backspace(&a.panel);
    type_text(&a, "6");
    CHECK_STR(a.panel.buf, "26");
    a.panel.row_count = 0;
    ev(&a, CU_ED_MOUSE_DOWN, 1000, 100, 0, CU_ED_MOD_SHIFT);
    ev(&a, CU_ED_MOUSE_UP, 1000, 100, 0, CU_ED_MOD_SHIFT);
    CHECK(!a.panel.editing && d.scene.clouds[1].has_bake && d.scene.clouds[1].bake.views == 26);
    CHECK_EQ_INT(d.cmd_count, n0 + 1);
    cu_edoc_select(&d, 1, false);
    /* an enum is stepped, not typed; a vanished row ends the typing without an edit */
    cu_panel_build(&a.panel, &d);
    CHECK(!cu_panel_begin_edit(&a.panel, find_row(&a.panel, CU_PA_FIELD, "bake.absorption", 0, 0)));
    CHECK(cu_panel_begin_edit(&a.panel, find_row(&a.panel, CU_PA_FIELD, "extinction", 0, 0)));
    cu_edoc_select(&d, 0, false);
    cu_panel_build(&a.panel, &d);
    CHECK(!a.panel.editing);
    /* the sun: typed elevation, range-checked */
    cu_edoc_select_clear(&d);
    cu_panel_build(&a.panel, &d);
    CHECK(cu_panel_begin_edit(&a.panel, 2) && a.panel.edit.action == CU_PA_SUN_ELEVATION);
    for (const char *c = "95"; *c; c++) cu_panel_char(&a.panel, (unsigned char)*c);
    CHECK(!cu_panel_commit(&a.panel, &d) && strstr(a.panel.msg, "outside [-89, 89]"));
    cu_panel_backspace(&a.panel);
    cu_panel_backspace(&a.panel);
    for (const char *c = "30"; *c; c++) cu_panel_char(&a.panel, (unsigned char)*c);
    CHECK(cu_panel_commit(&a.panel, &d));
    CHECK_NEAR(asin(d.scene.sun.direction[1]) * 180 / M_PI, 30, 1e-9);
    /* a cloud with more ellipsoids than rows: a note says how many are not shown, and the
     * "add ellipsoid" row is still there */
    for (int k = 0; k < 80; k++) CHECK(cu_edoc_ellipsoid_add(&d, 0, &(cu_ellipsoid){{k * 10.0, 0, 0}, {50, 50, 50}, 1, 0.2}));
    cu_edoc_select(&d, 0, false);
    cu_panel_build(&a.panel, &d);
    CHECK_EQ_INT(a.panel.rows[a.panel.row_count - 1].action, CU_PA_ELL_ADD);
    CHECK(strstr(a.panel.rows[a.panel.row_count - 2].text, "more ellipsoids (not shown)") != NULL);
    CHECK(a.panel.row_count <= CU_PANEL_MAX_ROWS);
    cu_edoc_free(&d);
}

TEST(editor_app, input_script_parse_and_errors) {
    cu_ed_script s;
    cu_error err = {0};
    const char *ok = "{\"events\": [{\"frame\": 1, \"type\": \"mouse_down\", \"x\": 3, \"y\": 4, \"button\": \"right\","
                     " \"mods\": \"ctrl+shift\"}, {\"frame\": 2, \"type\": \"key\", \"key\": \"z\"},"
                     " {\"frame\": 3, \"type\": \"wait_bakes\"}, {\"frame\": 4, \"type\": \"screenshot\", \"file\": \"a.png\"}]}";
    CHECK_MSG(cu_ed_script_parse(&s, ok, "t", NULL, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(s.count, 6); /* move + down, key down + up, wait, screenshot */
    CHECK_EQ_INT(s.items[1].ev.type, CU_ED_MOUSE_DOWN);
    CHECK_EQ_INT(s.items[1].ev.button, 1);
    CHECK_EQ_INT(s.items[1].ev.mods, CU_ED_MOD_CTRL | CU_ED_MOD_SHIFT);
    CHECK_EQ_INT(s.items[2].ev.key, 'Z');
    CHECK_EQ_INT(s.items[4].kind, CU_SCRIPT_WAIT_BAKES);
    CHECK_STR(s.items[5].file, "a.png");
    CHECK_EQ_INT(s.last_frame, 4);
    cu_ed_script_free(&s);
    /* typed text: one character event per byte; wait_reload */
    const char *typed = "{\"events\": [{\"frame\": 2, \"type\": \"text\", \"text\": \"-1.5e3\"},"
                        " {\"frame\": 3, \"type\": \"wait_reload\"}]}";
    CHECK_MSG(cu_ed_script_parse(&s, typed, "t", NULL, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(s.count, 7);
    CHECK_EQ_INT(s.items[0].ev.type, CU_ED_CHAR);
    CHECK_EQ_INT(s.items[0].ev.key, '-');
    CHECK_EQ_INT(s.items[5].ev.key, '3');
    CHECK_EQ_INT(s.items[6].kind, CU_SCRIPT_WAIT_RELOAD);
    cu_ed_script_free(&s);
    const char *bad[] = {"[]", "{\"events\": [{\"type\": \"key\"}]}",
                         "{\"events\": [{\"frame\": 1, \"type\": \"key\", \"key\": \"nope\"}]}",
                         "{\"events\": [{\"frame\": 2, \"type\": \"close\"}, {\"frame\": 1, \"type\": \"close\"}]}",
                         "{\"events\": [{\"frame\": 1, \"type\": \"teleport\"}]}",
                         "{\"events\": [{\"frame\": 1, \"type\": \"text\"}]}"};
    const char *want[] = {"\"events\" array", "needs \"frame\"", "unknown key \"nope\"", "must not decrease",
                          "unknown type \"teleport\"", "text needs \"text\""};
    for (int k = 0; k < 6; k++) {
        memset(&err, 0, sizeof err);
        CHECK(cu_ed_script_parse(&s, bad[k], "t", NULL, &err) == CU_EXIT_INPUT);
        CHECK_MSG(strstr(err.msg, want[k]) != NULL, "%d: %s", k, err.msg);
    }
}

/* The time of day in the editor (docs/time_of_day.md): ] and [ move it by 15 min (Shift: 1 h), the
 * sun follows systems/solar, the panel's time row shows it and steps it, undo brings back the
 * direction-only sun, and a direction set afterwards drops the time. */
TEST(editor_app, time_of_day_keys_and_panel_row) {
    cu_edoc d;
    open_doc(&d);
    cu_edapp a;
    cu_edapp_init(&a, &d, 1280, 720);
    CHECK(!d.scene.sun.has_time);
    double dir0[3];
    memcpy(dir0, d.scene.sun.direction, sizeof dir0);
    cu_sun_time t0 = cu_edoc_sun_time(&d); /* where the control starts: the minute nearest the direction */
    CHECK_NEAR(t0.latitude, 45, 0);
    CHECK_EQ_INT(t0.day, 172);
    for (int k = 0; k < 4; k++) {
        ev(&a, CU_ED_KEY_DOWN, 0, 0, ']', 0);
        ev(&a, CU_ED_KEY_UP, 0, 0, ']', 0);
    }
    CHECK(d.scene.sun.has_time);
    CHECK_NEAR(d.scene.sun.time.hours, cu_solar_wrap_hours(t0.hours + 1.0), 1e-9);
    cu_solar s;
    CHECK(cu_solar_at(d.scene.sun.time.hours, 45, 172, &s));
    CHECK(memcmp(d.scene.sun.direction, s.direction, sizeof s.direction) == 0);
    CHECK_MSG(strstr(a.status, "time of day") != NULL, "status \"%s\"", a.status);
    ev(&a, CU_ED_KEY_DOWN, 0, 0, '[', CU_ED_MOD_SHIFT);
    CHECK_NEAR(d.scene.sun.time.hours, cu_solar_wrap_hours(t0.hours), 1e-9);
    /* the panel row (nothing selected) */
    cu_panel p;
    cu_edoc_select_clear(&d);
    cu_panel_build(&p, &d);
    int tr = -1;
    for (int r = 0; r < p.row_count; r++)
        if (p.rows[r].action == CU_PA_SUN_TIME) tr = r;
    CHECK(tr >= 0);
    for (int r = 0; r < p.row_count; r++) CHECK(strncmp(p.rows[r].path, "sun.time", 8) != 0); /* no raw rows */
    int m = (int)lround(d.scene.sun.time.hours * 60) % 1440;
    char want[8];
    snprintf(want, sizeof want, "%02d:%02d", m / 60, m % 60);
    if (tr >= 0) {
        CHECK_STR(p.rows[tr].value, want);
        float bx, by, bw, bh;
        CHECK(cu_panel_button(&p, tr, 1, &bx, &by, &bw, &bh));
        CHECK(cu_panel_click(&p, &d, bx + 1, by + 1));
        CHECK_NEAR(d.scene.sun.time.hours, cu_solar_wrap_hours(t0.hours + 0.25), 1e-9);
    }
    /* saved and loaded back: the same sun */
    char *text = cu_scene_to_json(&d.scene);
    cu_scene r;
    cu_error err = {0};
    CHECK_MSG(cu_scene_load_memory(&r, text, strlen(text), "saved", &err) == 0, "%s", err.msg);
    CHECK(memcmp(r.sun.direction, d.scene.sun.direction, sizeof r.sun.direction) == 0);
    cu_scene_free(&r);
    free(text);
    /* undo all the way: the direction-only sun of the file */
    while (cu_edoc_undo(&d)) {}
    CHECK(!d.scene.sun.has_time);
    CHECK(memcmp(d.scene.sun.direction, dir0, sizeof dir0) == 0);
    /* a direction of its own drops the time */
    CHECK(cu_edoc_set_sun_time(&d, 8, 45, 172));
    CHECK(cu_edoc_set_sun(&d, (double[3]){0, 1, 1}));
    CHECK(!d.scene.sun.has_time);
    CHECK(!cu_edoc_set_sun_time(&d, 8, 91, 172));
    cu_edoc_free(&d);
}
