/* test_editor_fields.c — cloud fields in the editor core, headless (docs/editor.md "Cloud fields"):
 * a field edited as a whole (count, seed, move) re-expands and is one undoable command; breaking it
 * up replaces it by its clouds, undoably; undo restores the saved text byte for byte; the panel
 * shows the field as one item whose rows drive those commands. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "editor/editor.h"
#include "editor/panel.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"bake\": {\"views\": 8, \"resolution\": 64, \"voxels\": 32},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], \"ellipsoids\": [{\"radii\": [400, 250, 300]}]}],"
    " \"fields\": [{\"name\": \"sky\", \"templates\": [{\"cloud\": \"a\"}], \"seed\": 4, \"count\": 30,"
    "   \"area\": {\"min\": [-5000, -5000], \"max\": [5000, 5000]}, \"altitude\": [1500, 1700], \"heights\": 2}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60, \"near\": 1, \"far\": 100000}}";

static void open_doc(cu_edoc *d) {
    cu_scene s;
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(&s, k_scene, strlen(k_scene), "test", &err);
    CHECK_MSG(st == 0, "load: %s", err.msg);
    cu_edoc_init(d, &s, NULL);
}

static int made(const cu_edoc *d) {
    int n = 0;
    for (int i = 0; i < d->scene.cloud_count; i++) n += d->scene.clouds[i].field > 0;
    return n;
}

TEST(editor_fields, edit_as_a_whole_and_undo) {
    cu_edoc d;
    open_doc(&d);
    char *orig = cu_scene_to_json(&d.scene);
    CHECK_EQ_INT(made(&d), 30);
    CHECK_EQ_INT(cu_edoc_field_find(&d, "sky"), 0);
    CHECK_EQ_INT(cu_edoc_field_of(&d, 5), 0);
    CHECK_EQ_INT(cu_edoc_field_of(&d, 0), -1);
    /* its clouds are not selected one by one (an edit of one would not survive the save) */
    cu_edoc_select_all(&d);
    CHECK_EQ_INT(d.sel_count, 1);
    cu_edoc_select(&d, 5, false);
    CHECK_EQ_INT(d.sel_count, 0);
    {
        const double *p5 = d.scene.clouds[5].position;
        double o[3] = {p5[0], p5[1] + 5000, p5[2]}, dir[3] = {0, -1, 0};
        CHECK(cu_edoc_pick(&d, o, dir, NULL) != 5);
    }
    /* count */
    CHECK(cu_edoc_field_set(&d, 0, "count", 0, 50));
    CHECK_EQ_INT(made(&d), 50);
    CHECK(d.dirty);
    /* seed moves every cloud */
    double x0 = d.scene.clouds[1].position[0];
    CHECK(cu_edoc_field_set(&d, 0, "seed", 0, 5));
    CHECK(d.scene.clouds[1].position[0] != x0);
    /* move: every cloud of the field by the same offset */
    double before[3];
    memcpy(before, d.scene.clouds[7].position, sizeof before);
    CHECK(cu_edoc_field_move(&d, 0, 1000, -250));
    CHECK_NEAR(d.scene.clouds[7].position[0], before[0] + 1000, 1e-9);
    CHECK_NEAR(d.scene.clouds[7].position[2], before[2] - 250, 1e-9);
    CHECK(d.scene.clouds[7].position[1] == before[1]);
    CHECK_NEAR(d.scene.fields[0].area.min[0], -4000, 1e-9);
    /* a refused edit (coverage beside count) leaves everything as it was, no command */
    int top = d.cmd_top;
    char *mid = cu_scene_to_json(&d.scene);
    cu_test_capture_begin();
    CHECK(!cu_edoc_field_set(&d, 0, "coverage", 0, 0.5));
    cu_test_capture_end();
    CHECK_EQ_INT(d.cmd_top, top);
    char *mid2 = cu_scene_to_json(&d.scene);
    CHECK(mid && mid2 && strcmp(mid, mid2) == 0);
    CHECK_EQ_INT(made(&d), 50);
    /* undo all: the original text and clouds, clean again */
    while (cu_edoc_undo(&d)) {}
    char *back = cu_scene_to_json(&d.scene);
    CHECK(orig && back && strcmp(orig, back) == 0);
    CHECK_EQ_INT(made(&d), 30);
    CHECK(!d.dirty);
    /* redo all */
    while (cu_edoc_redo(&d)) {}
    char *fwd = cu_scene_to_json(&d.scene);
    CHECK(fwd && strcmp(fwd, mid) == 0);
    free(orig);
    free(mid);
    free(mid2);
    free(back);
    free(fwd);
    cu_edoc_free(&d);
}

TEST(editor_fields, break_up_is_undoable) {
    cu_edoc d;
    open_doc(&d);
    char *orig = cu_scene_to_json(&d.scene);
    cu_scene ref;
    CHECK(cu_reflect_copy(&cu_type_scene, &ref, &d.scene));
    CHECK(cu_edoc_field_break(&d, 0));
    CHECK_EQ_INT(d.scene.field_count, 0);
    CHECK_EQ_INT(d.scene.cloud_count, 31);
    CHECK_EQ_INT(made(&d), 0);
    /* the same clouds, now the file's own: saved as 31 clouds */
    for (int i = 0; i < 31; i++) {
        CHECK_STR(d.scene.clouds[i].name, ref.clouds[i].name);
        CHECK(memcmp(d.scene.clouds[i].position, ref.clouds[i].position, 24) == 0);
    }
    char *broken = cu_scene_to_json(&d.scene);
    CHECK(broken && strstr(broken, "\"sky-0029\"") && !strstr(broken, "\"fields\""));
    cu_scene re;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_memory(&re, broken, strlen(broken), "broken", &err), 0);
    CHECK_EQ_INT(re.cloud_count, 31);
    cu_scene_free(&re);
    CHECK(cu_edoc_undo(&d));
    char *back = cu_scene_to_json(&d.scene);
    CHECK(orig && back && strcmp(orig, back) == 0);
    CHECK_EQ_INT(made(&d), 30);
    CHECK(cu_edoc_redo(&d));
    CHECK_EQ_INT(d.scene.field_count, 0);
    free(orig);
    free(broken);
    free(back);
    cu_scene_free(&ref);
    cu_edoc_free(&d);
}

TEST(editor_fields, panel_shows_the_field_as_one_item) {
    cu_edoc d;
    open_doc(&d);
    static cu_panel p;
    memset(&p, 0, sizeof p);
    cu_panel_build(&p, &d);
    int hdr = -1, count = -1, brk = -1, mvx = -1;
    for (int r = 0; r < p.row_count; r++) {
        if (strstr(p.rows[r].text, "field sky: 30 clouds from 1 templates")) hdr = r;
        if (p.rows[r].action == CU_PA_CFIELD && !strcmp(p.rows[r].path, "count")) count = r;
        if (p.rows[r].action == CU_PA_CFIELD_BREAK) brk = r;
        if (p.rows[r].action == CU_PA_CFIELD_MOVE && p.rows[r].elem == 0) mvx = r;
        CHECK_MSG(!strstr(p.rows[r].text, "sky-00"), "row %d names a field cloud: %s", r, p.rows[r].text);
    }
    CHECK(hdr >= 0 && count > hdr && brk > count && mvx > hdr);
    /* [+] on count, then on move x, then the break-up button */
    float x, y, w, h;
    CHECK(cu_panel_button(&p, count, 1, &x, &y, &w, &h));
    CHECK(cu_panel_click(&p, &d, x + 1, y + 1));
    CHECK(d.scene.fields[0].count > 30);
    CHECK_EQ_INT(made(&d), d.scene.fields[0].count);
    cu_panel_build(&p, &d);
    CHECK(cu_panel_button(&p, mvx, 1, &x, &y, &w, &h));
    CHECK(cu_panel_click(&p, &d, x + 1, y + 1));
    CHECK_NEAR(d.scene.fields[0].area.min[0], -4500, 1e-9);
    cu_panel_build(&p, &d);
    CHECK(cu_panel_button(&p, brk, 1, &x, &y, &w, &h));
    CHECK(cu_panel_click(&p, &d, x + 1, y + 1));
    CHECK_EQ_INT(d.scene.field_count, 0);
    CHECK(cu_edoc_undo(&d) && d.scene.field_count == 1);
    cu_edoc_free(&d);
}
