/* panel.c — the property panel generated from the reflection tables (panel.h). Rows are plain
 * text with [-]/[+] buttons drawn with the overlay's quads and stb_easy_font; the choice over
 * Dear ImGui is explained in docs/editor.md (no C++ in the build, no package to add, every row
 * still comes from cu_type_* so a new field appears without editor code).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "editor/panel.h"

static cu_panel_row *add_row(cu_panel *p) {
    if (p->row_count >= CU_PANEL_MAX_ROWS) return NULL;
    cu_panel_row *r = &p->rows[p->row_count++];
    memset(r, 0, sizeof *r);
    return r;
}

static void header(cu_panel *p, const char *fmt, const char *arg) {
    cu_panel_row *r = add_row(p);
    if (!r) return;
    snprintf(r->text, sizeof r->text, fmt, arg);
    r->action = CU_PA_HEADER;
}

static void value_text(const cu_field *f, double v, char *out, size_t n) {
    if (f->type == CU_F_ENUM) {
        const char *nm = cu_reflect_enum_name(f->enums, (int)v);
        snprintf(out, n, "%s", nm ? nm : "?");
    } else if (f->type == CU_F_BOOL) {
        snprintf(out, n, "%s", v != 0 ? "true" : "false");
    } else if (f->type == CU_F_F64 || f->type == CU_F_F32) {
        snprintf(out, n, "%.4g", v);
    } else {
        snprintf(out, n, "%.0f", v);
    }
}

/* Rows for the numeric fields of type t at `obj`, paths prefixed. read: the object the values are
 * shown from (an inherited section shows the scene's values). */
static void walk(cu_panel *p, const cu_type *t, const void *obj, const char *prefix, int cloud, int depth) {
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->flags & (CU_FIELD_HIDDEN | CU_FIELD_NOSAVE)) continue;
        char path[64];
        snprintf(path, sizeof path, "%s%s", prefix, f->name);
        if (cloud < 0 && (!strcmp(path, "version") || !strcmp(path, "sun.direction") || !strcmp(path, "camera") ||
                          !strcmp(path, "terrain")))
            continue;
        if (f->type == CU_F_ARRAY || f->type == CU_F_STR) continue;
        if (f->type == CU_F_STRUCT) {
            if (depth > 2) continue;
            const void *sub = cu_reflect_ptr(f, (void *)obj);
            bool inherited = (f->flags & CU_FIELD_PRESENCE) && f->present_offset &&
                             !*(const bool *)((const char *)obj + f->present_offset);
            char pre[64];
            snprintf(pre, sizeof pre, "%.60s.", path);
            char h[80];
            snprintf(h, sizeof h, "%s%s", path, inherited ? " (inherited)" : "");
            header(p, "%s", h);
            walk(p, f->sub, sub, pre, cloud, depth + 1);
            continue;
        }
        for (int e = 0; e < f->count; e++) {
            double v = 0;
            cu_reflect_get_number(f, obj, e, &v);
            cu_panel_row *r = add_row(p);
            if (!r) return;
            char val[48];
            value_text(f, v, val, sizeof val);
            const char *axis = f->count == 3 ? (e == 0 ? ".x" : e == 1 ? ".y" : ".z") : "";
            snprintf(r->text, sizeof r->text, "%*s%s%s = %s %s", 2 * depth, "", f->name, axis, val,
                     f->units ? f->units : "");
            r->action = CU_PA_FIELD;
            snprintf(r->path, sizeof r->path, "%s", path);
            r->cloud = cloud;
            r->elem = e;
        }
    }
}

void cu_panel_build(cu_panel *p, const cu_edoc *d) {
    p->x = 8;
    p->y = 8;
    p->width = 340;
    p->row_h = 17;
    p->scale = 1.4f;
    p->row_count = 0;
    int sel = d->sel_count == 1 ? cu_edoc_selected_index(d, 0) : -1;
    if (sel >= 0) {
        const cu_cloud_desc *c = &d->scene.clouds[sel];
        header(p, "cloud \"%s\"", c->name);
        /* an inherited section is shown with the values it inherits */
        cu_cloud_desc shown = *c;
        if (!c->has_bake) shown.bake = d->scene.bake;
        if (!c->has_phase) shown.phase = c->has_bake ? c->bake.phase : d->scene.bake.phase;
        walk(p, &cu_type_cloud, &shown, "", sel, 0);
        for (int k = 0; k < c->ellipsoid_count; k++) {
            cu_panel_row *r = add_row(p);
            if (!r) break;
            const cu_ellipsoid *e = &c->ellipsoids[k];
            snprintf(r->text, sizeof r->text, "ell %d (%.0f %.0f %.0f) r %.0f %.0f %.0f", k, e->center[0], e->center[1],
                     e->center[2], e->radii[0], e->radii[1], e->radii[2]);
            r->action = CU_PA_ELL_RADIUS;
            r->cloud = sel;
            r->elem = k;
            if (c->ellipsoid_count > 1 && (r = add_row(p))) {
                snprintf(r->text, sizeof r->text, "  remove ellipsoid %d", k);
                r->action = CU_PA_ELL_REMOVE;
                r->cloud = sel;
                r->elem = k;
                r->one_button = true;
            }
        }
        cu_panel_row *r = add_row(p);
        if (r) {
            snprintf(r->text, sizeof r->text, "add ellipsoid");
            r->action = CU_PA_ELL_ADD;
            r->cloud = sel;
            r->one_button = true;
        }
    } else {
        char h[64];
        snprintf(h, sizeof h, "%d selected", d->sel_count);
        header(p, "scene (%s)", d->sel_count ? h : "nothing selected");
        const double *s = d->scene.sun.direction;
        double az = atan2(s[2], s[0]) * 180 / M_PI, el = asin(fmax(-1, fmin(1, s[1]))) * 180 / M_PI;
        cu_panel_row *r = add_row(p);
        if (r) {
            snprintf(r->text, sizeof r->text, "sun azimuth = %.1f deg", az);
            r->action = CU_PA_SUN_AZIMUTH;
            r->cloud = -1;
        }
        if ((r = add_row(p))) {
            snprintf(r->text, sizeof r->text, "sun elevation = %.1f deg", el);
            r->action = CU_PA_SUN_ELEVATION;
            r->cloud = -1;
        }
        walk(p, &cu_type_scene, &d->scene, "", -1, 0);
    }
}

bool cu_panel_contains(const cu_panel *p, double x, double y) {
    return x >= p->x && x < p->x + p->width && y >= p->y && y < p->y + p->row_h * (float)p->row_count + 6;
}

bool cu_panel_button(const cu_panel *p, int r, int k, float *x, float *y, float *w, float *h) {
    if (r < 0 || r >= p->row_count) return false;
    const cu_panel_row *row = &p->rows[r];
    if (row->action == CU_PA_HEADER || row->action == CU_PA_NONE) return false;
    if (row->one_button && k == 0) return false;
    *w = 18;
    *h = p->row_h - 3;
    *x = p->x + p->width - (k == 0 ? 44 : 22);
    *y = p->y + 3 + p->row_h * (float)r;
    return true;
}

static double step_value(const cu_field *f, double v, int dir) {
    if (f->type == CU_F_BOOL) return v != 0 ? 0 : 1;
    if (f->type == CU_F_ENUM) {
        int n = 0;
        while (f->enums[n].name) n++;
        int cur = 0;
        for (int k = 0; k < n; k++)
            if (f->enums[k].value == (int)v) cur = k;
        return f->enums[((cur + dir) % n + n) % n].value;
    }
    double nv;
    if (f->type == CU_F_F64 || f->type == CU_F_F32) {
        double st = fabs(v) * 0.1;
        if (st < 1e-3) st = f->min < f->max ? (f->max - f->min) / 100 : 0.01;
        if (st > 1e3 && f->min < f->max) st = fmin(st, (f->max - f->min) / 100);
        if (f->units && !strcmp(f->units, "deg")) st = 5;
        if (f->units && !strcmp(f->units, "m") && st < 50) st = 50;
        nv = v + dir * st;
    } else {
        double st = fmax(1, floor(fabs(v) / 4));
        nv = v + dir * st;
    }
    if (f->min < f->max) nv = fmax(f->min, fmin(f->max, nv));
    return nv;
}

static const cu_field *field_of(const cu_type *t, const char *path) {
    char buf[64];
    snprintf(buf, sizeof buf, "%s", path);
    char *p = buf;
    for (;;) {
        char *dot = strchr(p, '.');
        if (dot) *dot = 0;
        const cu_field *f = cu_reflect_field(t, p);
        if (!f || !dot) return f;
        t = f->sub;
        p = dot + 1;
    }
}

static bool apply(const cu_panel_row *r, cu_edoc *d, int dir) {
    switch (r->action) {
    case CU_PA_FIELD: {
        const cu_field *f = field_of(r->cloud < 0 ? &cu_type_scene : &cu_type_cloud, r->path);
        double v = 0;
        if (!f) return false;
        if (r->cloud >= 0 && !strncmp(r->path, "bake.", 5) && !d->scene.clouds[r->cloud].has_bake)
            cu_edoc_get_field(d, -1, r->path, r->elem, &v); /* inherited: step from what it shows */
        else if (!cu_edoc_get_field(d, r->cloud, r->path, r->elem, &v))
            return false;
        if (r->cloud >= 0 && !strcmp(r->path, "position")) {
            cu_edoc_select(d, r->cloud, false);
            double dv[3] = {0, 0, 0};
            dv[r->elem] = step_value(f, v, dir) - v;
            return cu_edoc_translate(d, dv[0], dv[1], dv[2]);
        }
        return cu_edoc_set_field(d, r->cloud, r->path, r->elem, step_value(f, v, dir));
    }
    case CU_PA_ELL_RADIUS: {
        const cu_ellipsoid *e = &d->scene.clouds[r->cloud].ellipsoids[r->elem];
        double f = pow(1.1, dir), rad[3] = {e->radii[0] * f, e->radii[1] * f, e->radii[2] * f};
        return cu_edoc_ellipsoid_set(d, r->cloud, r->elem, NULL, rad);
    }
    case CU_PA_ELL_REMOVE:
        return cu_edoc_ellipsoid_remove(d, r->cloud, r->elem);
    case CU_PA_ELL_ADD: {
        const cu_cloud_desc *c = &d->scene.clouds[r->cloud];
        const cu_ellipsoid *last = &c->ellipsoids[c->ellipsoid_count - 1];
        cu_ellipsoid e = *last;
        e.center[0] += last->radii[0];
        return cu_edoc_ellipsoid_add(d, r->cloud, &e);
    }
    case CU_PA_SUN_AZIMUTH:
    case CU_PA_SUN_ELEVATION: {
        const double *s = d->scene.sun.direction;
        double az = atan2(s[2], s[0]), el = asin(fmax(-1, fmin(1, s[1])));
        if (r->action == CU_PA_SUN_AZIMUTH)
            az += dir * 5 * M_PI / 180;
        else
            el = fmax(-M_PI / 2 + 0.01, fmin(M_PI / 2 - 0.01, el + dir * 5 * M_PI / 180));
        double nd[3] = {cos(el) * cos(az), sin(el), cos(el) * sin(az)};
        return cu_edoc_set_sun(d, nd);
    }
    default:
        return false;
    }
}

bool cu_panel_click(cu_panel *p, cu_edoc *d, double x, double y) {
    for (int r = 0; r < p->row_count; r++)
        for (int k = 0; k < 2; k++) {
            float bx, by, bw, bh;
            if (!cu_panel_button(p, r, k, &bx, &by, &bw, &bh)) continue;
            if (x >= bx && x < bx + bw && y >= by && y < by + bh) {
                apply(&p->rows[r], d, k == 0 ? -1 : 1);
                return true;
            }
        }
    return false;
}

void cu_panel_draw(const cu_panel *p, cu_ovl *o) {
    static const float bg[4] = {0.05f, 0.06f, 0.09f, 0.78f}, fg[4] = {0.92f, 0.94f, 0.97f, 1},
                       hd[4] = {1.0f, 0.85f, 0.3f, 1}, btn[4] = {0.25f, 0.3f, 0.4f, 0.95f}, bt[4] = {1, 1, 1, 1};
    cu_ovl_rect(o, p->x, p->y, p->width, p->row_h * (float)p->row_count + 6, bg);
    for (int r = 0; r < p->row_count; r++) {
        const cu_panel_row *row = &p->rows[r];
        float ty = p->y + 5 + p->row_h * (float)r;
        cu_ovl_text(o, p->x + 6, ty, p->scale, row->text, row->action == CU_PA_HEADER ? hd : fg);
        for (int k = 0; k < 2; k++) {
            float bx, by, bw, bh;
            if (!cu_panel_button(p, r, k, &bx, &by, &bw, &bh)) continue;
            cu_ovl_rect(o, bx, by, bw, bh, btn);
            const char *s = k == 0 ? "-" : row->action == CU_PA_ELL_REMOVE ? "x" : "+";
            cu_ovl_text(o, bx + 5, by + 2, p->scale, s, bt);
        }
    }
}
