/* edit_ops.c — the editor's undoable commands (docs/editor.md): every edit of the document is a
 * cu_edcmd holding whole before/after copies of the clouds it touches (by name) or of the scene's
 * global part, pushed on a linear undo stack (a new command drops what could be redone).
 * Copies are deep (cu_reflect_copy of cu_type_cloud), so undo restores ellipsoid arrays exactly
 * and cu_scene_to_json after undo equals the original byte for byte (tests/unit/test_editor.c).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "editor/editor.h"
#include "solar/solar.h"

/* ---- cloud array helpers ---- */

static bool clouds_insert(cu_scene *s, int at, const cu_cloud_desc *c) {
    cu_cloud_desc *n = realloc(s->clouds, sizeof *n * (size_t)(s->cloud_count + 1));
    if (!n) return false;
    s->clouds = n;
    if (at < 0 || at > s->cloud_count) at = s->cloud_count;
    memmove(&n[at + 1], &n[at], sizeof *n * (size_t)(s->cloud_count - at));
    if (!cu_reflect_copy(&cu_type_cloud, &n[at], c)) {
        memmove(&n[at], &n[at + 1], sizeof *n * (size_t)(s->cloud_count - at));
        return false;
    }
    s->cloud_count++;
    return true;
}

static void clouds_remove(cu_scene *s, int at) {
    if (at < 0 || at >= s->cloud_count) return;
    cu_reflect_free(&cu_type_cloud, &s->clouds[at]);
    memmove(&s->clouds[at], &s->clouds[at + 1], sizeof *s->clouds * (size_t)(s->cloud_count - at - 1));
    s->cloud_count--;
}

static void cloud_replace(cu_scene *s, int at, const cu_cloud_desc *c) {
    cu_cloud_desc tmp;
    if (!cu_reflect_copy(&cu_type_cloud, &tmp, c)) return;
    cu_reflect_free(&cu_type_cloud, &s->clouds[at]);
    s->clouds[at] = tmp;
}

static bool needs_rebake(const cu_cloud_desc *a, const cu_cloud_desc *b) {
    cu_cloud_desc x = *a;
    memcpy(x.position, b->position, sizeof x.position); /* shallow: only for the comparison */
    return !cu_reflect_equal_except(&cu_type_cloud, &x, b, CU_FIELD_NOSAVE);
}

static void globals_of(const cu_scene *s, cu_scene *g) {
    *g = *s;
    g->clouds = NULL;
    g->cloud_count = 0;
    g->fields = NULL; /* fields are edited by SCENE commands (field_ops.c) */
    g->field_count = 0;
}

static void globals_apply(cu_scene *s, const cu_scene *g) {
    cu_cloud_desc *c = s->clouds;
    int n = s->cloud_count;
    cu_cloud_field *fl = s->fields;
    int nf = s->field_count;
    char path[sizeof s->path];
    memcpy(path, s->path, sizeof path);
    *s = *g;
    s->clouds = c;
    s->cloud_count = n;
    s->fields = fl;
    s->field_count = nf;
    memcpy(s->path, path, sizeof path);
}

/* The whole scene replaced by a deep copy of g (SCENE commands), its path kept. */
static void scene_apply(cu_scene *s, const cu_scene *g) {
    cu_scene n;
    if (!cu_reflect_copy(&cu_type_scene, &n, g)) return;
    memcpy(n.path, s->path, sizeof n.path);
    cu_scene_free(s);
    *s = n;
}

/* ---- commands ---- */

static void cmd_free(cu_edcmd *c) {
    for (int k = 0; k < c->n; k++) {
        if (c->before) cu_reflect_free(&cu_type_cloud, &c->before[k]);
        if (c->after) cu_reflect_free(&cu_type_cloud, &c->after[k]);
    }
    free(c->before);
    free(c->after);
    free(c->index);
    if (c->kind == CU_EDCMD_SCENE) {
        cu_scene_free(&c->gbefore);
        cu_scene_free(&c->gafter);
    }
    memset(c, 0, sizeof *c);
}

void cu_edoc__history_free(cu_edoc *d);
void cu_edoc__history_free(cu_edoc *d) {
    for (int i = 0; i < d->cmd_count; i++) cmd_free(&d->cmds[i]);
    free(d->cmds);
    d->cmds = NULL;
    d->cmd_count = d->cmd_top = d->cmd_cap = 0;
}

/* Drop entry i of the history (hot reload), keeping the others in order. */
void cu_edoc__history_drop(cu_edoc *d, int i);
void cu_edoc__history_drop(cu_edoc *d, int i) {
    cmd_free(&d->cmds[i]);
    memmove(&d->cmds[i], &d->cmds[i + 1], sizeof *d->cmds * (size_t)(d->cmd_count - i - 1));
    d->cmd_count--;
    if (i < d->cmd_top) d->cmd_top--;
}

static bool cmd_push(cu_edoc *d, cu_edcmd *c) {
    for (int i = d->cmd_top; i < d->cmd_count; i++) cmd_free(&d->cmds[i]);
    d->cmd_count = d->cmd_top;
    if (d->cmd_count == d->cmd_cap) {
        int cap = d->cmd_cap ? d->cmd_cap * 2 : 32;
        cu_edcmd *n = realloc(d->cmds, sizeof *n * (size_t)cap);
        if (!n) {
            cmd_free(c);
            return false;
        }
        d->cmds = n;
        d->cmd_cap = cap;
    }
    c->serial = ++d->next_serial;
    d->cmds[d->cmd_count++] = *c;
    d->cmd_top = d->cmd_count;
    cu_edoc__update_dirty(d);
    return true;
}

/* Apply a command forward (redo) or backward (undo) to the scene. */
static void cmd_apply(cu_edoc *d, const cu_edcmd *c, bool forward) {
    cu_scene *s = &d->scene;
    switch (c->kind) {
    case CU_EDCMD_MODIFY:
        for (int k = 0; k < c->n; k++) {
            const cu_cloud_desc *from = forward ? &c->before[k] : &c->after[k];
            const cu_cloud_desc *to = forward ? &c->after[k] : &c->before[k];
            int i = cu_edoc_find(d, from->name);
            if (i < 0) continue;
            cloud_replace(s, i, to);
            if (strcmp(from->name, to->name)) d->chg_structure = true;
            cu_edoc__note(d, to->name, needs_rebake(from, to));
        }
        break;
    case CU_EDCMD_INSERT:
    case CU_EDCMD_DELETE: {
        bool add = (c->kind == CU_EDCMD_INSERT) == forward;
        const cu_cloud_desc *v = c->kind == CU_EDCMD_INSERT ? c->after : c->before;
        if (add) {
            for (int k = 0; k < c->n; k++) {
                clouds_insert(s, c->index ? c->index[k] : s->cloud_count, &v[k]);
                cu_edoc__note(d, v[k].name, true);
            }
        } else {
            for (int k = c->n - 1; k >= 0; k--) clouds_remove(s, cu_edoc_find(d, v[k].name));
        }
        d->chg_structure = true;
        break;
    }
    case CU_EDCMD_GLOBAL:
        globals_apply(s, forward ? &c->gafter : &c->gbefore);
        d->chg_global = true;
        break;
    case CU_EDCMD_SCENE:
        scene_apply(s, forward ? &c->gafter : &c->gbefore);
        d->chg_structure = true;
        for (int i = 0; i < s->cloud_count; i++) cu_edoc__note(d, s->clouds[i].name, true);
        break;
    }
    d->revision++;
    cu_edoc__update_dirty(d);
}

bool cu_edoc__push_scene(cu_edoc *d, const char *label, cu_scene *before) {
    cu_edcmd c = {.kind = CU_EDCMD_SCENE};
    snprintf(c.label, sizeof c.label, "%s", label);
    c.gbefore = *before;
    if (!cu_reflect_copy(&cu_type_scene, &c.gafter, &d->scene)) {
        cu_scene_free(&c.gbefore);
        return false;
    }
    d->revision++;
    d->chg_structure = true;
    return cmd_push(d, &c);
}

bool cu_edoc_undo(cu_edoc *d) {
    if (d->in_tx) cu_edoc_cancel(d);
    if (d->cmd_top == 0) return false;
    cmd_apply(d, &d->cmds[--d->cmd_top], false);
    return true;
}

bool cu_edoc_redo(cu_edoc *d) {
    if (d->in_tx) cu_edoc_cancel(d);
    if (d->cmd_top >= d->cmd_count) return false;
    cmd_apply(d, &d->cmds[d->cmd_top++], true);
    return true;
}

/* ---- transactions ---- */

static void tx_free(cu_edoc *d) {
    for (int k = 0; k < d->tx_n; k++) cu_reflect_free(&cu_type_cloud, &d->tx_before[k]);
    free(d->tx_before);
    d->tx_before = NULL;
    d->tx_n = 0;
    d->in_tx = false;
}

static bool tx_begin_indices(cu_edoc *d, const int *idx, int n) {
    if (d->in_tx) cu_edoc_cancel(d);
    if (n <= 0) return false;
    d->tx_before = calloc((size_t)n, sizeof *d->tx_before);
    if (!d->tx_before) return false;
    for (int k = 0; k < n; k++) {
        if (!cu_reflect_copy(&cu_type_cloud, &d->tx_before[k], &d->scene.clouds[idx[k]])) {
            d->tx_n = k;
            tx_free(d);
            return false;
        }
    }
    d->tx_n = n;
    d->in_tx = true;
    return true;
}

static int selected_indices(const cu_edoc *d, int *out) {
    int n = 0;
    for (int k = 0; k < d->sel_count; k++) {
        int i = cu_edoc_find(d, d->sel[k]);
        if (i >= 0) out[n++] = i;
    }
    return n;
}

bool cu_edoc_begin(cu_edoc *d) {
    int idx[CU_EDOC_MAX_SELECT];
    return tx_begin_indices(d, idx, selected_indices(d, idx));
}

void cu_edoc_cancel(cu_edoc *d) {
    if (!d->in_tx) return;
    for (int k = 0; k < d->tx_n; k++) {
        int i = cu_edoc_find(d, d->tx_before[k].name);
        if (i >= 0) {
            cloud_replace(&d->scene, i, &d->tx_before[k]);
            cu_edoc__note(d, d->tx_before[k].name, true);
        }
    }
    tx_free(d);
    d->revision++;
    cu_edoc__update_dirty(d);
}

bool cu_edoc_commit(cu_edoc *d, const char *label) {
    if (!d->in_tx) return false;
    cu_edcmd c = {.kind = CU_EDCMD_MODIFY};
    snprintf(c.label, sizeof c.label, "%s", label ? label : "edit");
    c.before = calloc((size_t)d->tx_n, sizeof *c.before);
    c.after = calloc((size_t)d->tx_n, sizeof *c.after);
    bool ok = c.before && c.after;
    for (int k = 0; ok && k < d->tx_n; k++) {
        int i = cu_edoc_find(d, d->tx_before[k].name);
        if (i < 0) continue;
        if (cu_reflect_equal_except(&cu_type_cloud, &d->tx_before[k], &d->scene.clouds[i], CU_FIELD_NOSAVE)) continue;
        if (!cu_reflect_copy(&cu_type_cloud, &c.after[c.n], &d->scene.clouds[i])) break;
        c.before[c.n] = d->tx_before[k]; /* ownership moves into the command */
        memset(&d->tx_before[k], 0, sizeof d->tx_before[k]);
        c.n++;
    }
    tx_free(d);
    if (!ok || c.n == 0) {
        cmd_free(&c);
        return false;
    }
    return cmd_push(d, &c);
}

/* Live edits: recompute the selection from the snapshot each time (no drift). */
static void live_each(cu_edoc *d, void (*fn)(cu_cloud_desc *c, const cu_cloud_desc *orig, const double *p, void *u),
                      void *u) {
    if (!d->in_tx) return;
    double ctr[3] = {0, 0, 0};
    for (int k = 0; k < d->tx_n; k++)
        for (int a = 0; a < 3; a++) ctr[a] += d->tx_before[k].position[a] / d->tx_n;
    for (int k = 0; k < d->tx_n; k++) {
        int i = cu_edoc_find(d, d->tx_before[k].name);
        if (i < 0) continue;
        fn(&d->scene.clouds[i], &d->tx_before[k], ctr, u);
    }
    d->revision++;
    cu_edoc__update_dirty(d);
}

static void do_translate(cu_cloud_desc *c, const cu_cloud_desc *o, const double *ctr, void *u) {
    (void)ctr;
    const double *dv = u;
    for (int a = 0; a < 3; a++) c->position[a] = o->position[a] + dv[a];
}

static void do_rotate(cu_cloud_desc *c, const cu_cloud_desc *o, const double *ctr, void *u) {
    double deg = *(const double *)u;
    double y = fmod(o->yaw + deg, 360.0);
    c->yaw = y;
    /* yaw: object +x to world +z at 90 degrees, so a point turns by (x, z) → (x cos − z sin, x sin + z cos) */
    double r = deg * M_PI / 180.0, x = o->position[0] - ctr[0], z = o->position[2] - ctr[2];
    c->position[0] = ctr[0] + x * cos(r) - z * sin(r);
    c->position[2] = ctr[2] + x * sin(r) + z * cos(r);
}

static void do_scale(cu_cloud_desc *c, const cu_cloud_desc *o, const double *ctr, void *u) {
    (void)ctr;
    double f = *(const double *)u;
    for (int k = 0; k < c->ellipsoid_count && k < o->ellipsoid_count; k++)
        for (int a = 0; a < 3; a++) {
            c->ellipsoids[k].center[a] = o->ellipsoids[k].center[a] * f;
            c->ellipsoids[k].radii[a] = o->ellipsoids[k].radii[a] * f;
        }
}

static void note_tx(cu_edoc *d, bool rebake) {
    for (int k = 0; k < d->tx_n; k++) cu_edoc__note(d, d->tx_before[k].name, rebake);
}

void cu_edoc_live_translate(cu_edoc *d, double dx, double dy, double dz) {
    double v[3] = {dx, dy, dz};
    live_each(d, do_translate, v);
    note_tx(d, false);
}

void cu_edoc_live_rotate(cu_edoc *d, double degrees) {
    live_each(d, do_rotate, &degrees);
    note_tx(d, true);
}

void cu_edoc_live_scale(cu_edoc *d, double factor) {
    if (!(factor > 0)) return;
    live_each(d, do_scale, &factor);
    note_tx(d, true);
}

bool cu_edoc_translate(cu_edoc *d, double dx, double dy, double dz) {
    if (!cu_edoc_begin(d)) return false;
    cu_edoc_live_translate(d, dx, dy, dz);
    return cu_edoc_commit(d, "move");
}

bool cu_edoc_set_height(cu_edoc *d, double y) {
    if (!cu_edoc_begin(d)) return false;
    for (int k = 0; k < d->tx_n; k++) {
        int i = cu_edoc_find(d, d->tx_before[k].name);
        d->scene.clouds[i].position[1] = y;
    }
    note_tx(d, false);
    d->revision++;
    return cu_edoc_commit(d, "height");
}

bool cu_edoc_rotate(cu_edoc *d, double degrees) {
    if (!cu_edoc_begin(d)) return false;
    cu_edoc_live_rotate(d, degrees);
    return cu_edoc_commit(d, "rotate");
}

bool cu_edoc_scale(cu_edoc *d, double factor) {
    if (!(factor > 0) || !cu_edoc_begin(d)) return false;
    cu_edoc_live_scale(d, factor);
    return cu_edoc_commit(d, "scale");
}

/* ---- structural commands ---- */

static void unique_name(const cu_edoc *d, const char *base, char out[CU_NAME_MAX]) {
    char stem[CU_NAME_MAX];
    snprintf(stem, sizeof stem, "%s", base[0] ? base : "cloud");
    /* strip a trailing _<digits> so copies of copies count up instead of growing */
    size_t n = strlen(stem), j = n;
    while (j > 0 && stem[j - 1] >= '0' && stem[j - 1] <= '9') j--;
    if (j < n && j > 0 && stem[j - 1] == '_') stem[j - 1] = 0;
    stem[CU_NAME_MAX - 8] = 0;
    for (int k = 1; k < 1000000; k++) {
        snprintf(out, CU_NAME_MAX, "%.50s_%d", stem, k);
        if (cu_edoc_find(d, out) < 0) return;
    }
}

static bool push_insert(cu_edoc *d, cu_cloud_desc *copies, int n, const char *label) {
    cu_edcmd c = {.kind = CU_EDCMD_INSERT, .n = n, .after = copies};
    snprintf(c.label, sizeof c.label, "%s", label);
    cmd_apply(d, &c, true);
    if (!cmd_push(d, &c)) return false;
    cu_edoc_select_clear(d);
    for (int k = 0; k < n; k++) cu_edoc_select(d, cu_edoc_find(d, copies[k].name), true);
    return true;
}

bool cu_edoc_duplicate(cu_edoc *d, const double offset[3]) {
    int idx[CU_EDOC_MAX_SELECT];
    int n = selected_indices(d, idx);
    if (n == 0) return false;
    cu_cloud_desc *copies = calloc((size_t)n, sizeof *copies);
    if (!copies) return false;
    for (int k = 0; k < n; k++) {
        cu_reflect_copy(&cu_type_cloud, &copies[k], &d->scene.clouds[idx[k]]);
        /* unique against the scene and the copies made so far */
        char nm[CU_NAME_MAX];
        for (;;) {
            unique_name(d, copies[k].name, nm);
            bool clash = false;
            for (int j = 0; j < k; j++) clash |= !strcmp(copies[j].name, nm);
            if (!clash) break;
            snprintf(copies[k].name, sizeof copies[k].name, "%s", nm);
        }
        snprintf(copies[k].name, sizeof copies[k].name, "%s", nm);
        for (int a = 0; a < 3; a++) copies[k].position[a] += offset ? offset[a] : 0;
    }
    return push_insert(d, copies, n, "duplicate");
}

static cu_ellipsoid g_tmpl_ell[3] = {
    {{0, 0, 0}, {400, 250, 350}, 1.0, 0.2},
    {{300, 80, 100}, {250, 200, 250}, 1.0, 0.2},
    {{-280, 40, -60}, {230, 180, 220}, 1.0, 0.2},
};

const cu_cloud_desc *cu_edoc_template(void) {
    static cu_cloud_desc t;
    static bool made;
    if (!made) {
        cu_reflect_defaults(&cu_type_cloud, &t);
        snprintf(t.name, sizeof t.name, "cumulus");
        t.ellipsoids = g_tmpl_ell;
        t.ellipsoid_count = 3;
        made = true;
    }
    return &t;
}

bool cu_edoc_add(cu_edoc *d, const cu_cloud_desc *tmpl, const double position[3]) {
    if (!tmpl) tmpl = cu_edoc_template();
    cu_cloud_desc *c = calloc(1, sizeof *c);
    if (!c || !cu_reflect_copy(&cu_type_cloud, c, tmpl)) {
        free(c);
        return false;
    }
    if (cu_edoc_find(d, c->name) >= 0 || !c->name[0]) unique_name(d, c->name, c->name);
    if (position) memcpy(c->position, position, sizeof c->position);
    return push_insert(d, c, 1, "add");
}

bool cu_edoc_delete(cu_edoc *d) {
    int idx[CU_EDOC_MAX_SELECT];
    int n = selected_indices(d, idx);
    if (n == 0) return false;
    /* ascending indices, so undo re-inserts each at its original place */
    for (int a = 1; a < n; a++)
        for (int b = a; b > 0 && idx[b - 1] > idx[b]; b--) {
            int t = idx[b];
            idx[b] = idx[b - 1];
            idx[b - 1] = t;
        }
    cu_edcmd c = {.kind = CU_EDCMD_DELETE, .n = n};
    snprintf(c.label, sizeof c.label, "delete");
    c.before = calloc((size_t)n, sizeof *c.before);
    c.index = calloc((size_t)n, sizeof *c.index);
    if (!c.before || !c.index) {
        cmd_free(&c);
        return false;
    }
    for (int k = 0; k < n; k++) {
        cu_reflect_copy(&cu_type_cloud, &c.before[k], &d->scene.clouds[idx[k]]);
        c.index[k] = idx[k];
    }
    cmd_apply(d, &c, true);
    cu_edoc_select_clear(d);
    return cmd_push(d, &c);
}

/* ---- ellipsoids and fields of one cloud ---- */

static bool cloud_begin(cu_edoc *d, int i) {
    if (i < 0 || i >= d->scene.cloud_count) return false;
    return tx_begin_indices(d, &i, 1);
}

bool cu_edoc_ellipsoid_add(cu_edoc *d, int i, const cu_ellipsoid *e) {
    if (!cloud_begin(d, i)) return false;
    cu_cloud_desc *c = &d->scene.clouds[i];
    const cu_field *f = cu_reflect_field(&cu_type_cloud, "ellipsoids");
    int n = c->ellipsoid_count;
    if (n >= CU_MAX_ELLIPSOIDS || !cu_reflect_array_resize(f, c, n + 1)) {
        cu_edoc_cancel(d);
        return false;
    }
    if (e) c->ellipsoids[n] = *e;
    cu_edoc__note(d, c->name, true);
    d->revision++;
    return cu_edoc_commit(d, "ellipsoid add");
}

bool cu_edoc_ellipsoid_remove(cu_edoc *d, int i, int k) {
    if (i < 0 || i >= d->scene.cloud_count) return false;
    cu_cloud_desc *c = &d->scene.clouds[i];
    if (k < 0 || k >= c->ellipsoid_count || c->ellipsoid_count <= 1) return false;
    if (!cloud_begin(d, i)) return false;
    c = &d->scene.clouds[i];
    memmove(&c->ellipsoids[k], &c->ellipsoids[k + 1], sizeof *c->ellipsoids * (size_t)(c->ellipsoid_count - k - 1));
    c->ellipsoid_count--;
    cu_edoc__note(d, c->name, true);
    d->revision++;
    return cu_edoc_commit(d, "ellipsoid remove");
}

bool cu_edoc_ellipsoid_set(cu_edoc *d, int i, int k, const double center[3], const double radii[3]) {
    if (i < 0 || i >= d->scene.cloud_count) return false;
    cu_cloud_desc *c = &d->scene.clouds[i];
    if (k < 0 || k >= c->ellipsoid_count) return false;
    for (int a = 0; radii && a < 3; a++)
        if (!(radii[a] > 0)) return false;
    if (!cloud_begin(d, i)) return false;
    c = &d->scene.clouds[i];
    if (center) memcpy(c->ellipsoids[k].center, center, sizeof c->ellipsoids[k].center);
    if (radii) memcpy(c->ellipsoids[k].radii, radii, sizeof c->ellipsoids[k].radii);
    cu_edoc__note(d, c->name, true);
    d->revision++;
    return cu_edoc_commit(d, "ellipsoid");
}

/* One scalar of ellipsoid k of cloud i by its reflected field name ("center", "radii",
 * "density_center", ...): the panel's typed values. The field's range is the scene schema's. */
bool cu_edoc_ellipsoid_set_field(cu_edoc *d, int i, int k, const char *name, int elem, double value) {
    if (i < 0 || i >= d->scene.cloud_count || k < 0 || k >= d->scene.clouds[i].ellipsoid_count) return false;
    const cu_field *f = cu_reflect_field(&cu_type_ellipsoid, name);
    double old;
    if (!f || f->type == CU_F_ARRAY || f->type == CU_F_STRUCT || f->type == CU_F_STR || elem < 0 || elem >= f->count ||
        isnan(value) || !cu_reflect_in_range(f, value) ||
        !cu_reflect_get_number(f, &d->scene.clouds[i].ellipsoids[k], elem, &old)) {
        cu_log(CU_LOG_WARN, "EDIT", "%s: cannot set ellipsoid %d %s[%d] = %g (unknown field or out of range)",
               d->scene.clouds[i].name, k, name, elem, value);
        return false;
    }
    if (old == value) return false; /* no change, no command */
    if (!cloud_begin(d, i)) return false;
    cu_cloud_desc *c = &d->scene.clouds[i];
    cu_reflect_set_number(f, &c->ellipsoids[k], elem, value);
    cu_edoc__note(d, c->name, true);
    d->revision++;
    return cu_edoc_commit(d, "ellipsoid");
}

/* Resolve "a.b.c" to a field and the object holding it. *presence: the bool to set when the path
 * went through an optional section (a cloud's "bake"/"phase"), and the section's field. */
static const cu_field *resolve(const cu_type *t, void *obj, const char *path, void **holder, bool **presence,
                               const cu_field **section, void **section_obj) {
    const cu_field *sec = NULL;
    void *sobj = NULL;
    const cu_field *f = cu_reflect_path(t, obj, path, holder, &sec, &sobj);
    *presence = f && sec ? (bool *)((char *)sobj + sec->present_offset) : NULL;
    if (f && sec) {
        *section = sec;
        *section_obj = sobj;
    }
    return f;
}

bool cu_edoc_get_field(const cu_edoc *d, int i, const char *path, int elem, double *out) {
    void *root = i < 0 ? (void *)&d->scene : (void *)&d->scene.clouds[i];
    if (i >= d->scene.cloud_count) return false;
    void *holder, *sobj;
    bool *pres;
    const cu_field *sec;
    const cu_field *f = resolve(i < 0 ? &cu_type_scene : &cu_type_cloud, root, path, &holder, &pres, &sec, &sobj);
    return f && cu_reflect_get_number(f, holder, elem, out);
}

bool cu_edoc_set_field(cu_edoc *d, int i, const char *path, int elem, double value) {
    if (i >= d->scene.cloud_count) return false;
    bool global = i < 0;
    cu_scene gb;
    if (global) {
        globals_of(&d->scene, &gb);
    } else if (!cloud_begin(d, i)) {
        return false;
    }
    void *root = global ? (void *)&d->scene : (void *)&d->scene.clouds[i];
    void *holder, *sobj;
    bool *pres;
    const cu_field *sec = NULL;
    const cu_field *f = resolve(global ? &cu_type_scene : &cu_type_cloud, root, path, &holder, &pres, &sec, &sobj);
    double old;
    if (!f || f->type == CU_F_ARRAY || f->type == CU_F_STRUCT || f->type == CU_F_STR ||
        !cu_reflect_get_number(f, holder, elem, &old) || !cu_reflect_in_range(f, value) || isnan(value)) {
        cu_log(CU_LOG_WARN, "EDIT", "%s: cannot set %s[%d] = %g (unknown field or out of range)", global ? "scene" : d->scene.clouds[i].name,
                    path, elem, value);
        if (!global) cu_edoc_cancel(d);
        return false;
    }
    if (pres && !*pres && !global) {
        /* start the cloud's override from what it inherits */
        cu_cloud_desc *c = &d->scene.clouds[i];
        if (sec == cu_reflect_field(&cu_type_cloud, "bake")) {
            c->bake = d->scene.bake;
        } else {
            c->phase = c->has_bake ? c->bake.phase : d->scene.bake.phase;
        }
        *pres = true;
        (void)sobj;
    }
    cu_reflect_set_number(f, holder, elem, value);
    cu_bake_settings *bs = holder == (void *)&d->scene.bake ? &d->scene.bake
                           : !global && holder == (void *)&d->scene.clouds[i].bake ? &d->scene.clouds[i].bake : NULL;
    char why[200];
    const char *bad = bs ? cu_bake_settings_problem(bs, why, sizeof why) : NULL;
    if (bad) { /* a value the scene check would refuse on the next load: not applied */
        cu_reflect_set_number(f, holder, elem, old);
        cu_log(CU_LOG_WARN, "EDIT", "%s: %s = %g refused: %s", global ? "scene" : d->scene.clouds[i].name, path, value, why);
        if (!global) cu_edoc_cancel(d);
        return false;
    }
    if (f->flags & CU_FIELD_UNIT) {
        double *v = cu_reflect_ptr(f, holder), l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (l > 0)
            for (int a = 0; a < 3; a++) v[a] /= l;
    }
    if (global) {
        cu_edcmd c = {.kind = CU_EDCMD_GLOBAL};
        snprintf(c.label, sizeof c.label, "%s", path);
        c.gbefore = gb;
        globals_of(&d->scene, &c.gafter);
        d->chg_global = true;
        d->revision++;
        cu_edoc__update_dirty(d);
        return cmd_push(d, &c);
    }
    bool moved_only = !strcmp(path, "position");
    cu_edoc__note(d, d->scene.clouds[i].name, !moved_only);
    d->revision++;
    return cu_edoc_commit(d, path);
}

bool cu_edoc_set_sun(cu_edoc *d, const double dir[3]) {
    double l = sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
    if (!(l > 0)) return false;
    cu_edcmd c = {.kind = CU_EDCMD_GLOBAL};
    snprintf(c.label, sizeof c.label, "sun");
    globals_of(&d->scene, &c.gbefore);
    for (int a = 0; a < 3; a++) d->scene.sun.direction[a] = dir[a] / l;
    d->scene.sun.has_time = false; /* a direction of its own: the time would set another on load */
    globals_of(&d->scene, &c.gafter);
    d->chg_global = true;
    d->revision++;
    cu_edoc__update_dirty(d);
    return cmd_push(d, &c);
}

bool cu_edoc_set_sun_time(cu_edoc *d, double hours, double latitude, int day) {
    cu_solar at;
    double h = cu_solar_wrap_hours(hours);
    if (!cu_solar_at(h, latitude, day, &at)) return false;
    cu_edcmd c = {.kind = CU_EDCMD_GLOBAL};
    snprintf(c.label, sizeof c.label, "time of day");
    globals_of(&d->scene, &c.gbefore);
    d->scene.sun.has_time = true;
    d->scene.sun.time = (cu_sun_time){h, latitude, day};
    for (int a = 0; a < 3; a++) d->scene.sun.direction[a] = at.direction[a];
    globals_of(&d->scene, &c.gafter);
    d->chg_global = true;
    d->revision++;
    cu_edoc__update_dirty(d);
    return cmd_push(d, &c);
}

cu_sun_time cu_edoc_sun_time(const cu_edoc *d) {
    if (d->scene.sun.has_time) return d->scene.sun.time;
    cu_sun_time t;
    cu_reflect_defaults(&cu_type_sun_time, &t);
    t.hours = cu_solar_nearest_hours(d->scene.sun.direction, t.latitude, t.day);
    return t;
}

bool cu_edoc_step_sun_time(cu_edoc *d, double minutes) {
    cu_sun_time t = cu_edoc_sun_time(d);
    return cu_edoc_set_sun_time(d, t.hours + minutes / 60.0, t.latitude, t.day);
}
