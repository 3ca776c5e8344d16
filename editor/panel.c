/* panel.c — the property panel generated from the reflection tables (panel.h). Rows are plain
 * text with [-]/[+] buttons drawn with the overlay's quads and stb_easy_font; the choice over
 * Dear ImGui is explained in docs/editor.md (no C++ in the build, no package to add, every row
 * still comes from cu_type_* so a new field appears without editor code). Typing a number and
 * scrolling are here too: the rows are rebuilt every frame, so the row being typed into is kept by
 * identity (action, path, cloud, ellipsoid, element) rather than by index.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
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

static void compose(cu_panel_row *r) {
    char t[sizeof r->text];
    snprintf(t, sizeof t, "%s = %s%s%s", r->label, r->value, r->units[0] ? " " : "", r->units);
    memcpy(r->text, t, sizeof t);
}

/* A row showing field f's value v; numbers (not enums or bools) can be typed, within f's range. */
static void number_row(cu_panel_row *r, const cu_field *f, double v, const char *label) {
    snprintf(r->label, sizeof r->label, "%s", label);
    value_text(f, v, r->value, sizeof r->value);
    snprintf(r->units, sizeof r->units, "%s", f->units ? f->units : "");
    compose(r);
    r->editable = f->type != CU_F_ENUM && f->type != CU_F_BOOL;
    r->integer = f->type != CU_F_F64 && f->type != CU_F_F32;
    r->min = f->min;
    r->max = f->max;
}

/* Rows for the numeric fields of type t at `obj`, paths prefixed. read: the object the values are
 * shown from (an inherited section shows the scene's values). */
static void walk(cu_panel *p, const cu_type *t, const void *obj, const char *prefix, int cloud, int depth) {
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->flags & (CU_FIELD_HIDDEN | CU_FIELD_NOSAVE)) continue;
        char path[64];
        snprintf(path, sizeof path, "%s%s", prefix, f->name);
        if (cloud < 0 && (!strcmp(path, "version") || !strcmp(path, "sun.direction") || !strcmp(path, "sun.time") || !strcmp(path, "camera") ||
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
            /* a 3-vector's scalars are .x/.y/.z, any other vector's [k] */
            char axis[16] = "";
            if (f->count == 3) snprintf(axis, sizeof axis, ".%c", "xyz"[e]);
            else if (f->count > 1) snprintf(axis, sizeof axis, "[%d]", e);
            char label[64];
            snprintf(label, sizeof label, "%*s%s%s", 2 * depth, "", f->name, axis);
            number_row(r, f, v, label);
            r->action = CU_PA_FIELD;
            snprintf(r->path, sizeof r->path, "%s", path);
            r->cloud = cloud;
            r->elem = e;
        }
    }
}

static bool same_target(const cu_panel_row *a, const cu_panel_row *b) {
    return a->action == b->action && a->cloud == b->cloud && a->elem == b->elem && a->ell == b->ell &&
           !strcmp(a->path, b->path);
}

static int find_edit(const cu_panel *p) {
    for (int r = 0; p->editing && r < p->row_count; r++)
        if (same_target(&p->rows[r], &p->edit)) return r;
    return -1;
}

static void say(cu_panel *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void say(cu_panel *p, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(p->msg, sizeof p->msg, fmt, ap);
    va_end(ap);
    p->msg_serial++;
}

/* Each cloud field as one item (docs/editor.md "Cloud fields"): its keys, a move, a break-up. */
static void field_rows(cu_panel *p, const cu_edoc *d) {
    static const char *keys[] = {"count", "coverage", "seed", "heights", "yaws", "altitude"};
    for (int k = 0; k < d->scene.field_count; k++) {
        const cu_cloud_field *fl = &d->scene.fields[k];
        int n = 0;
        for (int i = 0; i < d->scene.cloud_count; i++) n += d->scene.clouds[i].field == k + 1;
        char h[120];
        snprintf(h, sizeof h, "%.40s: %d clouds from %d templates", fl->name, n, fl->template_count + fl->cloud_count);
        header(p, "field %s", h);
        for (size_t q = 0; q < sizeof keys / sizeof keys[0]; q++) {
            const cu_field *f = cu_reflect_field(&cu_type_cloud_field, keys[q]);
            for (int e = 0; f && e < f->count; e++) {
                cu_panel_row *r = add_row(p);
                if (!r) return;
                double v = 0;
                cu_reflect_get_number(f, fl, e, &v);
                char label[64];
                snprintf(label, sizeof label, "  %s%s", f->name, f->count > 1 ? (e ? "[1]" : "[0]") : "");
                number_row(r, f, v, label);
                r->action = CU_PA_CFIELD;
                snprintf(r->path, sizeof r->path, "%s", f->name);
                r->cloud = -1;
                r->ell = k;
                r->elem = e;
            }
        }
        for (int e = 0; e < 2; e++) {
            cu_panel_row *r = add_row(p);
            if (!r) return;
            snprintf(r->text, sizeof r->text, "  move %s (area %.0f .. %.0f m)", e ? "z" : "x", fl->area.min[e], fl->area.max[e]);
            r->action = CU_PA_CFIELD_MOVE;
            r->cloud = -1;
            r->ell = k;
            r->elem = e;
        }
        cu_panel_row *r = add_row(p);
        if (!r) return;
        snprintf(r->text, sizeof r->text, "  break up into %d clouds", n);
        r->action = CU_PA_CFIELD_BREAK;
        r->cloud = -1;
        r->ell = k;
        r->one_button = true;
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
            /* keep two rows for the "not shown" note and "add ellipsoid" */
            if (p->row_count + 10 + 2 > CU_PANEL_MAX_ROWS) { /* an ellipsoid takes at most 10 rows */
                char h[64];
                snprintf(h, sizeof h, "%d more ellipsoids (not shown)", c->ellipsoid_count - k);
                header(p, "%s", h);
                break;
            }
            cu_panel_row *r = add_row(p);
            if (!r) break;
            const cu_ellipsoid *e = &c->ellipsoids[k];
            /* the ellipsoid's header row scales its radii; below it, one row per scalar of
             * cu_type_ellipsoid (centre, radii, densities), typed or stepped */
            snprintf(r->text, sizeof r->text, "ellipsoid %d (radii x1.1)", k);
            r->action = CU_PA_ELL_RADIUS;
            r->cloud = sel;
            r->ell = k;
            for (int fi = 0; fi < cu_type_ellipsoid.field_count; fi++) {
                const cu_field *f = &cu_type_ellipsoid.fields[fi];
                if (f->flags & (CU_FIELD_HIDDEN | CU_FIELD_NOSAVE) || f->type == CU_F_ARRAY || f->type == CU_F_STRUCT ||
                    f->type == CU_F_STR)
                    continue;
                for (int a = 0; a < f->count; a++) {
                    double v = 0;
                    cu_reflect_get_number(f, e, a, &v);
                    if (!(r = add_row(p))) break;
                    char label[64];
                    snprintf(label, sizeof label, "  %s%s", f->name, f->count == 3 ? (a == 0 ? ".x" : a == 1 ? ".y" : ".z") : "");
                    number_row(r, f, v, label);
                    r->action = CU_PA_ELL_FIELD;
                    snprintf(r->path, sizeof r->path, "%s", f->name);
                    r->cloud = sel;
                    r->ell = k;
                    r->elem = a;
                }
            }
            if (c->ellipsoid_count > 1 && (r = add_row(p))) {
                snprintf(r->text, sizeof r->text, "  remove ellipsoid %d", k);
                r->action = CU_PA_ELL_REMOVE;
                r->cloud = sel;
                r->ell = k;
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
        for (int k = 0; k < 2; k++) {
            cu_panel_row *r = add_row(p);
            if (!r) break;
            snprintf(r->label, sizeof r->label, "sun %s", k ? "elevation" : "azimuth");
            snprintf(r->value, sizeof r->value, "%.1f", k ? el : az);
            snprintf(r->units, sizeof r->units, "deg");
            compose(r);
            r->action = k ? CU_PA_SUN_ELEVATION : CU_PA_SUN_AZIMUTH;
            r->cloud = -1;
            r->editable = true;
            r->min = k ? -89 : -360;
            r->max = k ? 89 : 360;
        }
        cu_panel_row *tr = add_row(p); /* the time of day ([ and ] step it too) */
        if (tr) {
            cu_sun_time t = cu_edoc_sun_time(d);
            int m = (int)lround(t.hours * 60.0) % (24 * 60);
            snprintf(tr->label, sizeof tr->label, "time of day%s", d->scene.sun.has_time ? "" : " (from direction)");
            snprintf(tr->value, sizeof tr->value, "%02d:%02d", m / 60, m % 60);
            snprintf(tr->units, sizeof tr->units, "%.0fN d%d", t.latitude, t.day);
            compose(tr);
            tr->action = CU_PA_SUN_TIME;
            tr->cloud = -1;
            tr->editable = true;
            tr->min = 0;
            tr->max = 24;
        }
        walk(p, &cu_type_scene, &d->scene, "", -1, 0);
        field_rows(p, d);
    }
    /* the row being typed into is gone (the selection changed, the ellipsoid was removed): the
     * typing ends without an edit */
    if (p->editing && find_edit(p) < 0) p->editing = false;
    int vis = cu_panel_visible_rows(p), top = p->row_count - vis;
    if (p->scroll > top) p->scroll = top;
    if (p->scroll < 0) p->scroll = 0;
}

int cu_panel_visible_rows(const cu_panel *p) {
    if (!(p->view_h > 0)) return p->row_count;
    int n = (int)((p->view_h - 6) / p->row_h);
    if (n < 1) n = 1;
    return n < p->row_count ? n : p->row_count;
}

bool cu_panel_scroll(cu_panel *p, int rows) {
    int top = p->row_count - cu_panel_visible_rows(p), s = p->scroll + rows;
    if (s > top) s = top;
    if (s < 0) s = 0;
    bool moved = s != p->scroll;
    p->scroll = s;
    return moved;
}

bool cu_panel_row_y(const cu_panel *p, int r, float *y) {
    if (r < p->scroll || r >= p->scroll + cu_panel_visible_rows(p) || r >= p->row_count) return false;
    *y = p->y + 3 + p->row_h * (float)(r - p->scroll);
    return true;
}

bool cu_panel_contains(const cu_panel *p, double x, double y) {
    return x >= p->x && x < p->x + p->width && y >= p->y &&
           y < p->y + p->row_h * (float)cu_panel_visible_rows(p) + 6;
}

bool cu_panel_button(const cu_panel *p, int r, int k, float *x, float *y, float *w, float *h) {
    if (r < 0 || r >= p->row_count) return false;
    const cu_panel_row *row = &p->rows[r];
    if (row->action == CU_PA_HEADER || row->action == CU_PA_NONE) return false;
    if (row->one_button && k == 0) return false;
    if (!cu_panel_row_y(p, r, y)) return false;
    *w = 18;
    *h = p->row_h - 3;
    *x = p->x + p->width - (k == 0 ? 44 : 22);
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

static bool apply(const cu_panel_row *r, cu_edoc *d, int dir) {
    switch (r->action) {
    case CU_PA_FIELD: {
        const cu_field *f = cu_reflect_path(r->cloud < 0 ? &cu_type_scene : &cu_type_cloud, NULL, r->path, NULL, NULL, NULL);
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
        const cu_ellipsoid *e = &d->scene.clouds[r->cloud].ellipsoids[r->ell];
        double f = pow(1.1, dir), rad[3] = {e->radii[0] * f, e->radii[1] * f, e->radii[2] * f};
        return cu_edoc_ellipsoid_set(d, r->cloud, r->ell, NULL, rad);
    }
    case CU_PA_ELL_FIELD: {
        const cu_field *f = cu_reflect_field(&cu_type_ellipsoid, r->path);
        double v = 0;
        if (!f || !cu_reflect_get_number(f, &d->scene.clouds[r->cloud].ellipsoids[r->ell], r->elem, &v)) return false;
        return cu_edoc_ellipsoid_set_field(d, r->cloud, r->ell, r->path, r->elem, step_value(f, v, dir));
    }
    case CU_PA_ELL_REMOVE:
        return cu_edoc_ellipsoid_remove(d, r->cloud, r->ell);
    case CU_PA_CFIELD: {
        const cu_field *f = cu_reflect_field(&cu_type_cloud_field, r->path);
        double v = 0;
        if (!f || r->ell >= d->scene.field_count || !cu_reflect_get_number(f, &d->scene.fields[r->ell], r->elem, &v))
            return false;
        return cu_edoc_field_set(d, r->ell, r->path, r->elem, step_value(f, v, dir));
    }
    case CU_PA_CFIELD_MOVE:
        return cu_edoc_field_move(d, r->ell, r->elem ? 0 : dir * 500.0, r->elem ? dir * 500.0 : 0);
    case CU_PA_CFIELD_BREAK:
        return cu_edoc_field_break(d, r->ell);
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
    case CU_PA_SUN_TIME:
        return cu_edoc_step_sun_time(d, dir * 15.0);
    default:
        return false;
    }
}

/* Set row r's target to v (typed): one command, as a step would be. */
static bool set_value(const cu_panel_row *r, cu_edoc *d, double v) {
    switch (r->action) {
    case CU_PA_FIELD: {
        if (r->cloud >= 0 && !strcmp(r->path, "position")) {
            double cur = d->scene.clouds[r->cloud].position[r->elem], dv[3] = {0, 0, 0};
            dv[r->elem] = v - cur;
            cu_edoc_select(d, r->cloud, false);
            return cu_edoc_translate(d, dv[0], dv[1], dv[2]);
        }
        return cu_edoc_set_field(d, r->cloud, r->path, r->elem, v);
    }
    case CU_PA_ELL_FIELD:
        return cu_edoc_ellipsoid_set_field(d, r->cloud, r->ell, r->path, r->elem, v);
    case CU_PA_CFIELD:
        return cu_edoc_field_set(d, r->ell, r->path, r->elem, v);
    case CU_PA_SUN_AZIMUTH:
    case CU_PA_SUN_ELEVATION: {
        const double *s = d->scene.sun.direction;
        double az = atan2(s[2], s[0]), el = asin(fmax(-1, fmin(1, s[1])));
        if (r->action == CU_PA_SUN_AZIMUTH) az = v * M_PI / 180;
        else el = v * M_PI / 180;
        double nd[3] = {cos(el) * cos(az), sin(el), cos(el) * sin(az)};
        return cu_edoc_set_sun(d, nd);
    }
    case CU_PA_SUN_TIME: {
        cu_sun_time t = cu_edoc_sun_time(d);
        return cu_edoc_set_sun_time(d, v, t.latitude, t.day);
    }
    default:
        return false;
    }
}

bool cu_panel_begin_edit(cu_panel *p, int r) {
    if (r < 0 || r >= p->row_count || !p->rows[r].editable) return false;
    p->editing = true;
    p->edit = p->rows[r];
    p->buf[0] = 0; /* typing replaces the value (Backspace on an empty field does nothing) */
    say(p, "%s: type a value, Enter sets it, Esc cancels", p->rows[r].label + strspn(p->rows[r].label, " "));
    return true;
}

bool cu_panel_char(cu_panel *p, unsigned c) {
    if (!p->editing || !strchr("0123456789.-+eE", (int)c) || c == 0) return false;
    size_t n = strlen(p->buf);
    if (n + 1 >= sizeof p->buf) return false;
    p->buf[n] = (char)c;
    p->buf[n + 1] = 0;
    return true;
}

void cu_panel_backspace(cu_panel *p) {
    size_t n = strlen(p->buf);
    if (p->editing && n) p->buf[n - 1] = 0;
}

void cu_panel_cancel(cu_panel *p) {
    if (p->editing) say(p, "%s: not changed", p->edit.label + strspn(p->edit.label, " "));
    p->editing = false;
}

bool cu_panel_commit(cu_panel *p, cu_edoc *d) {
    if (!p->editing) return false;
    const cu_panel_row *r = &p->edit;
    const char *name = r->label + strspn(r->label, " ");
    char *end = NULL;
    double v = p->buf[0] ? strtod(p->buf, &end) : NAN;
    if (!p->buf[0] || *end || !isfinite(v)) {
        say(p, "%s: \"%s\" is not a number (Esc cancels)", name, p->buf);
        return false;
    }
    if (r->integer && v != floor(v)) {
        say(p, "%s: %s refused: a whole number is needed", name, p->buf);
        return false;
    }
    if (r->min < r->max && (v < r->min || v > r->max)) {
        say(p, "%s: %s refused: outside [%g, %g]", name, p->buf, r->min, r->max);
        return false;
    }
    cu_panel_row target = *r;
    p->editing = false;
    if (!set_value(&target, d, v)) {
        say(p, "%s: %s not applied (unchanged or refused, see the log)", name, p->buf);
        return false;
    }
    say(p, "%s = %s", name, p->buf);
    return true;
}

bool cu_panel_click(cu_panel *p, cu_edoc *d, double x, double y) {
    if (p->editing) cu_panel_commit(p, d); /* a click elsewhere ends the typing as Enter would */
    for (int r = 0; r < p->row_count; r++)
        for (int k = 0; k < 2; k++) {
            float bx, by, bw, bh;
            if (!cu_panel_button(p, r, k, &bx, &by, &bw, &bh)) continue;
            if (x >= bx && x < bx + bw && y >= by && y < by + bh) {
                p->editing = false;
                apply(&p->rows[r], d, k == 0 ? -1 : 1);
                return true;
            }
        }
    /* a click on an editable row's text (left of its buttons) opens it for typing */
    for (int r = 0; r < p->row_count; r++) {
        float ry;
        if (!cu_panel_row_y(p, r, &ry) || !p->rows[r].editable) continue;
        if (x >= p->x && x < p->x + p->width - 48 && y >= ry && y < ry + p->row_h) return cu_panel_begin_edit(p, r);
    }
    return false;
}

void cu_panel_draw(const cu_panel *p, cu_ovl *o) {
    static const float bg[4] = {0.05f, 0.06f, 0.09f, 0.78f}, fg[4] = {0.92f, 0.94f, 0.97f, 1},
                       hd[4] = {1.0f, 0.85f, 0.3f, 1}, btn[4] = {0.25f, 0.3f, 0.4f, 0.95f}, bt[4] = {1, 1, 1, 1},
                       ebg[4] = {0.95f, 0.95f, 0.85f, 1}, efg[4] = {0.05f, 0.05f, 0.1f, 1},
                       sb[4] = {0.5f, 0.55f, 0.65f, 0.9f};
    int vis = cu_panel_visible_rows(p);
    cu_ovl_rect(o, p->x, p->y, p->width, p->row_h * (float)vis + 6, bg);
    int er = find_edit(p);
    for (int r = p->scroll; r < p->scroll + vis && r < p->row_count; r++) {
        const cu_panel_row *row = &p->rows[r];
        float ty = p->y + 5 + p->row_h * (float)(r - p->scroll);
        if (r == er) {
            /* the label, then the text being typed in a light box with a caret */
            char lab[80];
            snprintf(lab, sizeof lab, "%s = ", row->label);
            float lx = p->x + 6 + cu_ovl_text(o, p->x + 6, ty, p->scale, lab, fg);
            char shown[40];
            snprintf(shown, sizeof shown, "%s_", p->buf);
            float w = cu_ovl_text_width(shown, p->scale) + 6;
            cu_ovl_rect(o, lx - 3, ty - 3, w < 60 ? 60 : w, p->row_h - 2, ebg);
            cu_ovl_text(o, lx, ty, p->scale, shown, efg);
        } else {
            cu_ovl_text(o, p->x + 6, ty, p->scale, row->text, row->action == CU_PA_HEADER ? hd : fg);
        }
        for (int k = 0; k < 2; k++) {
            float bx, by, bw, bh;
            if (!cu_panel_button(p, r, k, &bx, &by, &bw, &bh)) continue;
            cu_ovl_rect(o, bx, by, bw, bh, btn);
            const char *s = k == 0 ? "-" : row->action == CU_PA_ELL_REMOVE ? "x" : "+";
            cu_ovl_text(o, bx + 5, by + 2, p->scale, s, bt);
        }
    }
    if (vis < p->row_count) {
        /* a scroll bar at the panel's right edge: where the shown rows are among all */
        float th = p->row_h * (float)vis, y0 = p->y + 3 + th * (float)p->scroll / (float)p->row_count;
        cu_ovl_rect(o, p->x + p->width - 4, y0, 3, th * (float)vis / (float)p->row_count, sb);
    }
}
