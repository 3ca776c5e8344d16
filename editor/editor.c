/* editor.c — the editor document (docs/editor.md): scene + selection + baseline, save, hot reload by
 * cloud name, change notes for the renderer. See editor.h for the model; commands: edit_ops.c.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "editor/editor.h"

void cu_edoc__history_free(cu_edoc *d);
void cu_edoc__history_drop(cu_edoc *d, int i);

static void scene_copy(cu_scene *dst, const cu_scene *src) {
    if (!cu_reflect_copy(&cu_type_scene, dst, src)) memset(dst, 0, sizeof *dst);
    memcpy(dst->path, src->path, sizeof dst->path);
}

void cu_edoc_init(cu_edoc *d, cu_scene *s, const char *path) {
    memset(d, 0, sizeof *d);
    d->scene = *s;
    memset(s, 0, sizeof *s);
    scene_copy(&d->baseline, &d->scene);
    snprintf(d->path, sizeof d->path, "%s", path ? path : "");
}

cu_status cu_edoc_open(cu_edoc *d, const char *path, cu_error *err) {
    cu_scene s;
    bool def = !path || !path[0] || !strcmp(path, "-") || !strcmp(path, "default");
    cu_status st = def ? cu_scene_load_default(&s, err) : cu_scene_load_file(&s, path, err);
    if (st) return st;
    cu_edoc_init(d, &s, def ? NULL : path);
    return 0;
}

void cu_edoc_free(cu_edoc *d) {
    cu_edoc_cancel(d);
    cu_edoc__history_free(d);
    cu_scene_free(&d->scene);
    cu_scene_free(&d->baseline);
    free(d->sel);
    free(d->chg);
    free(d->chg_rebake);
    memset(d, 0, sizeof *d);
}

int cu_edoc_find(const cu_edoc *d, const char *name) {
    if (!name) return -1;
    for (int i = 0; i < d->scene.cloud_count; i++)
        if (!strcmp(d->scene.clouds[i].name, name)) return i;
    return -1;
}

bool cu_edoc_is_selected(const cu_edoc *d, const char *name) {
    for (int k = 0; k < d->sel_count; k++)
        if (!strcmp(d->sel[k], name)) return true;
    return false;
}

int cu_edoc_selected_index(const cu_edoc *d, int k) {
    return k >= 0 && k < d->sel_count ? cu_edoc_find(d, d->sel[k]) : -1;
}

bool cu_edoc_can_undo(const cu_edoc *d) { return d->cmd_top > 0; }
bool cu_edoc_can_redo(const cu_edoc *d) { return d->cmd_top < d->cmd_count; }
const char *cu_edoc_undo_label(const cu_edoc *d) { return d->cmd_top > 0 ? d->cmds[d->cmd_top - 1].label : NULL; }

bool cu_edoc_selection_center(const cu_edoc *d, double out[3]) {
    int n = 0;
    double c[3] = {0, 0, 0};
    for (int k = 0; k < d->sel_count; k++) {
        int i = cu_edoc_find(d, d->sel[k]);
        if (i < 0) continue;
        for (int a = 0; a < 3; a++) c[a] += d->scene.clouds[i].position[a];
        n++;
    }
    if (!n) return false;
    for (int a = 0; a < 3; a++) out[a] = c[a] / n;
    return true;
}

double cu_edoc_cloud_radius(const cu_edoc *d, int i) {
    if (i < 0 || i >= d->scene.cloud_count) return 0;
    const cu_cloud_desc *c = &d->scene.clouds[i];
    double r = 1;
    for (int k = 0; k < c->ellipsoid_count; k++) {
        const cu_ellipsoid *e = &c->ellipsoids[k];
        double m = fmax(e->radii[0], fmax(e->radii[1], e->radii[2]));
        double l = sqrt(e->center[0] * e->center[0] + e->center[1] * e->center[1] + e->center[2] * e->center[2]);
        if (l + m > r) r = l + m;
    }
    return r;
}

/* ---- selection ---- */

void cu_edoc_select_clear(cu_edoc *d) { d->sel_count = 0; }

static void sel_add(cu_edoc *d, const char *name) {
    if (cu_edoc_is_selected(d, name) || d->sel_count >= CU_EDOC_MAX_SELECT) return;
    if (!d->sel) d->sel = calloc(CU_EDOC_MAX_SELECT, sizeof *d->sel);
    if (!d->sel) return;
    snprintf(d->sel[d->sel_count++], CU_NAME_MAX, "%s", name);
}

void cu_edoc_select(cu_edoc *d, int index, bool add) {
    if (!add) d->sel_count = 0;
    /* a field's clouds are edited through their field (field_ops.c), never one by one */
    if (index >= 0 && index < d->scene.cloud_count && !d->scene.clouds[index].field)
        sel_add(d, d->scene.clouds[index].name);
}

void cu_edoc_select_toggle(cu_edoc *d, int index) {
    if (index < 0 || index >= d->scene.cloud_count || d->scene.clouds[index].field) return;
    const char *name = d->scene.clouds[index].name;
    for (int k = 0; k < d->sel_count; k++)
        if (!strcmp(d->sel[k], name)) {
            memmove(&d->sel[k], &d->sel[k + 1], sizeof *d->sel * (size_t)(d->sel_count - k - 1));
            d->sel_count--;
            return;
        }
    sel_add(d, name);
}

void cu_edoc_select_all(cu_edoc *d) {
    for (int i = 0; i < d->scene.cloud_count; i++)
        if (!d->scene.clouds[i].field) sel_add(d, d->scene.clouds[i].name);
}

/* ---- dirty + change notes ---- */

void cu_edoc__update_dirty(cu_edoc *d) {
    d->dirty = !cu_reflect_equal_except(&cu_type_scene, &d->scene, &d->baseline, CU_FIELD_NOSAVE);
}

void cu_edoc__note(cu_edoc *d, const char *name, bool rebake) {
    for (int k = 0; k < d->chg_count; k++)
        if (!strcmp(d->chg[k], name)) {
            d->chg_rebake[k] |= rebake;
            return;
        }
    if (d->chg_count == d->chg_cap) {
        int cap = d->chg_cap ? d->chg_cap * 2 : 16;
        char (*n)[CU_NAME_MAX] = realloc(d->chg, sizeof *n * (size_t)cap);
        if (!n) return;
        d->chg = n;
        uint8_t *r = realloc(d->chg_rebake, (size_t)cap);
        if (!r) return;
        d->chg_rebake = r;
        d->chg_cap = cap;
    }
    snprintf(d->chg[d->chg_count], CU_NAME_MAX, "%s", name);
    d->chg_rebake[d->chg_count++] = rebake;
}

int cu_edoc_drain_changes(cu_edoc *d, cu_edoc_change *out, int max, bool *global, bool *structure) {
    int n = d->chg_count < max ? d->chg_count : max;
    for (int k = 0; k < n; k++) {
        snprintf(out[k].name, sizeof out[k].name, "%s", d->chg[k]);
        out[k].rebake = d->chg_rebake[k];
    }
    if (global) *global = d->chg_global;
    if (structure) *structure = d->chg_structure || d->chg_count > max;
    d->chg_count = 0;
    d->chg_global = d->chg_structure = false;
    return n;
}

/* ---- files ---- */

cu_status cu_edoc_save(cu_edoc *d, const char *path, cu_error *err) {
    if (!path || !path[0]) path = d->path;
    if (!path[0]) {
        cu_error_set(err, CU_EXIT_INPUT, "the scene has no file yet: give a path to save to");
        return CU_EXIT_INPUT;
    }
    cu_status st = cu_scene_save_file(&d->scene, path, err);
    if (st) return st;
    if (path != d->path) snprintf(d->path, sizeof d->path, "%s", path);
    cu_scene_free(&d->baseline);
    scene_copy(&d->baseline, &d->scene);
    cu_edoc__update_dirty(d);
    return 0;
}

static const cu_cloud_desc *find_in(const cu_scene *s, const char *name) {
    for (int i = 0; i < s->cloud_count; i++)
        if (!strcmp(s->clouds[i].name, name)) return &s->clouds[i];
    return NULL;
}

static bool globals_equal(const cu_scene *a, const cu_scene *b) {
    cu_scene x = *a, y = *b;
    x.clouds = y.clouds = NULL;
    x.cloud_count = y.cloud_count = 0;
    return cu_reflect_equal_except(&cu_type_scene, &x, &y, CU_FIELD_NOSAVE);
}

static bool cmd_touches(const cu_edcmd *c, char (*names)[CU_NAME_MAX], int n, bool globals) {
    if (c->kind == CU_EDCMD_GLOBAL) return globals;
    for (int k = 0; k < c->n; k++) {
        const char *a = c->before ? c->before[k].name : NULL, *b = c->after ? c->after[k].name : NULL;
        for (int j = 0; j < n; j++)
            if ((a && !strcmp(a, names[j])) || (b && !strcmp(b, names[j]))) return true;
    }
    return false;
}

cu_status cu_edoc_reload_scene(cu_edoc *d, cu_scene *fresh, int *changed_out, int *dropped_out) {
    cu_edoc_cancel(d);
    const cu_scene *old = &d->baseline;
    /* which names changed on disk */
    int cap = old->cloud_count + fresh->cloud_count + 1, n = 0;
    char (*names)[CU_NAME_MAX] = calloc((size_t)cap, sizeof *names);
    if (!names) {
        cu_scene_free(fresh);
        return CU_EXIT_IO;
    }
    for (int i = 0; i < old->cloud_count; i++) {
        const cu_cloud_desc *f = find_in(fresh, old->clouds[i].name);
        if (!f || !cu_reflect_equal_except(&cu_type_cloud, f, &old->clouds[i], CU_FIELD_NOSAVE))
            snprintf(names[n++], CU_NAME_MAX, "%s", old->clouds[i].name);
    }
    for (int i = 0; i < fresh->cloud_count; i++)
        if (!find_in(old, fresh->clouds[i].name)) snprintf(names[n++], CU_NAME_MAX, "%s", fresh->clouds[i].name);
    bool gchanged = !globals_equal(old, fresh);

    /* merge: the file's order for clouds it has; the editor's version of unchanged ones; clouds
     * the editor added (in neither the old nor the new file) are kept at the end */
    cu_scene m;
    memset(&m, 0, sizeof m);
    const cu_scene *gsrc = gchanged ? fresh : &d->scene;
    cu_scene g = *gsrc;
    g.clouds = NULL;
    g.cloud_count = 0;
    if (!cu_reflect_copy(&cu_type_scene, &m, &g)) {
        free(names);
        cu_scene_free(fresh);
        return CU_EXIT_IO;
    }
    int total = fresh->cloud_count + d->scene.cloud_count;
    m.clouds = calloc((size_t)(total ? total : 1), sizeof *m.clouds);
    for (int i = 0; m.clouds && i < fresh->cloud_count; i++) {
        const char *nm = fresh->clouds[i].name;
        bool ch = false;
        for (int j = 0; j < n; j++) ch |= !strcmp(names[j], nm);
        int e = cu_edoc_find(d, nm);
        const cu_cloud_desc *src = (ch || e < 0) ? &fresh->clouds[i] : &d->scene.clouds[e];
        cu_reflect_copy(&cu_type_cloud, &m.clouds[m.cloud_count++], src);
    }
    for (int i = 0; m.clouds && i < d->scene.cloud_count; i++) {
        const char *nm = d->scene.clouds[i].name;
        if (find_in(old, nm) || find_in(fresh, nm)) continue;
        cu_reflect_copy(&cu_type_cloud, &m.clouds[m.cloud_count++], &d->scene.clouds[i]);
    }
    memcpy(m.path, d->scene.path, sizeof m.path);
    cu_scene_free(&d->scene);
    d->scene = m;
    cu_scene_free(&d->baseline);
    d->baseline = *fresh;
    memset(fresh, 0, sizeof *fresh);

    int dropped = 0;
    for (int i = d->cmd_count - 1; i >= 0; i--)
        if (cmd_touches(&d->cmds[i], names, n, gchanged)) {
            cu_edoc__history_drop(d, i);
            dropped++;
        }
    for (int j = 0; j < n; j++) cu_edoc__note(d, names[j], true);
    if (gchanged) d->chg_global = true;
    if (n) d->chg_structure = true;
    /* selection: drop names that no longer exist */
    for (int k = d->sel_count - 1; k >= 0; k--)
        if (cu_edoc_find(d, d->sel[k]) < 0) {
            memmove(&d->sel[k], &d->sel[k + 1], sizeof *d->sel * (size_t)(d->sel_count - k - 1));
            d->sel_count--;
        }
    d->revision++;
    cu_edoc__update_dirty(d);
    if (changed_out) *changed_out = n;
    if (dropped_out) *dropped_out = dropped;
    free(names);
    return 0;
}

cu_status cu_edoc_reload(cu_edoc *d, int *changed_out, int *dropped_out, cu_error *err) {
    if (!d->path[0]) {
        cu_error_set(err, CU_EXIT_INPUT, "the document has no file to reload");
        return CU_EXIT_INPUT;
    }
    cu_scene fresh;
    cu_status st = cu_scene_load_file(&fresh, d->path, err);
    if (st) return st;
    return cu_edoc_reload_scene(d, &fresh, changed_out, dropped_out);
}
