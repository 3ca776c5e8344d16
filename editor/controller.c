/* controller.c — events → camera, gestures and document commands (controller.h). No GL: the
 * window (app/cmd_edit.c), the input-script replay and the headless tests all drive this. The
 * view ray uses the renderer's camera model (renderer.h: look-at with world up +y, vertical fov,
 * aspect = width/height), so what is clicked is what is drawn.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "editor/controller.h"

#define DEG (M_PI / 180.0)

static void v3_norm(double v[3]) {
    double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (l > 0)
        for (int a = 0; a < 3; a++) v[a] /= l;
}

static void cross(const double a[3], const double b[3], double o[3]) {
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

void cu_edapp_status(cu_edapp *a, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(a->status, sizeof a->status, fmt, ap);
    va_end(ap);
    a->status_at = a->now;
}

static void forward_of(double yaw, double pitch, double f[3]) {
    f[0] = cos(pitch) * cos(yaw);
    f[1] = sin(pitch);
    f[2] = cos(pitch) * sin(yaw);
}

void cu_edapp_view(const cu_edapp *a, double eye[3], double look[3]) {
    double f[3];
    forward_of(a->yaw, a->pitch, f);
    if (a->fly) {
        for (int k = 0; k < 3; k++) {
            eye[k] = a->eye[k];
            look[k] = a->eye[k] + f[k] * 1000;
        }
    } else {
        for (int k = 0; k < 3; k++) {
            eye[k] = a->target[k] - f[k] * a->dist;
            look[k] = a->target[k];
        }
    }
}

void cu_edapp_ray(const cu_edapp *a, double x, double y, double o[3], double dir[3]) {
    double eye[3], look[3], f[3], r[3], u[3], up[3] = {0, 1, 0};
    cu_edapp_view(a, eye, look);
    for (int k = 0; k < 3; k++) f[k] = look[k] - eye[k];
    v3_norm(f);
    cross(f, up, r);
    v3_norm(r);
    cross(r, f, u);
    double th = tan(a->fov * DEG / 2), asp = (double)a->width / (a->height > 0 ? a->height : 1);
    double nx = (2 * x / a->width - 1) * th * asp, ny = (1 - 2 * y / a->height) * th;
    for (int k = 0; k < 3; k++) {
        o[k] = eye[k];
        dir[k] = f[k] + nx * r[k] + ny * u[k];
    }
    v3_norm(dir);
}

void cu_edapp_init(cu_edapp *a, cu_edoc *doc, int width, int height) {
    memset(a, 0, sizeof *a);
    a->doc = doc;
    a->width = width;
    a->height = height;
    a->fov = doc->scene.camera.fov > 0 ? doc->scene.camera.fov : 60;
    cu_edapp_camera_from_scene(a);
}

void cu_edapp_camera_from_scene(cu_edapp *a) {
    const cu_camera_desc *c = &a->doc->scene.camera;
    double d[3] = {c->look[0] - c->eye[0], c->look[1] - c->eye[1], c->look[2] - c->eye[2]};
    double l = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (!(l > 0)) {
        d[0] = 1;
        d[1] = d[2] = 0;
        l = 1000;
    }
    a->dist = l;
    for (int k = 0; k < 3; k++) {
        a->target[k] = c->look[k];
        a->eye[k] = c->eye[k];
    }
    a->yaw = atan2(d[2], d[0]);
    a->pitch = asin(fmax(-1, fmin(1, d[1] / l)));
}

void cu_edapp_frame_selection(cu_edapp *a) {
    double c[3];
    const cu_edoc *d = a->doc;
    if (!cu_edoc_selection_center(d, c)) return;
    double r = 1;
    for (int k = 0; k < d->sel_count; k++) {
        int i = cu_edoc_selected_index(d, k);
        if (i < 0) continue;
        double rr = cu_edoc_cloud_radius(d, i), dx = d->scene.clouds[i].position[0] - c[0],
               dy = d->scene.clouds[i].position[1] - c[1], dz = d->scene.clouds[i].position[2] - c[2];
        rr += sqrt(dx * dx + dy * dy + dz * dz);
        if (rr > r) r = rr;
    }
    memcpy(a->target, c, sizeof a->target);
    a->dist = r / sin(a->fov * DEG / 2) * 1.2;
    if (a->fly) {
        double f[3];
        forward_of(a->yaw, a->pitch, f);
        for (int k = 0; k < 3; k++) a->eye[k] = c[k] - f[k] * a->dist;
    }
}

/* The point under the cursor on the plane y = h (false when the ray misses it). */
static bool plane_point(const cu_edapp *a, double x, double y, double h, double out[3]) {
    double o[3], dir[3];
    cu_edapp_ray(a, x, y, o, dir);
    double t = cu_ray_plane_y(o, dir, h);
    if (t < 0) return false;
    for (int k = 0; k < 3; k++) out[k] = o[k] + t * dir[k];
    return true;
}

static void end_gesture(cu_edapp *a, bool commit) {
    static const char *names[] = {"", "move", "height", "rotate", "scale", ""};
    if (a->tool >= CU_TOOL_MOVE && a->tool <= CU_TOOL_SCALE) {
        if (commit) {
            if (cu_edoc_commit(a->doc, names[a->tool])) {
                a->gestures++;
                cu_edapp_status(a, "%s", names[a->tool]);
            }
        } else {
            cu_edoc_cancel(a->doc);
            cu_edapp_status(a, "%s cancelled", names[a->tool]);
        }
    }
    a->tool = CU_TOOL_NONE;
}

static void key_down(cu_edapp *a, int key, int mods) {
    cu_edoc *d = a->doc;
    bool ctrl = mods & CU_ED_MOD_CTRL, shift = mods & CU_ED_MOD_SHIFT;
    if (a->panel.editing) {
        /* typing into a panel field: the text arrives as CU_ED_CHAR; of the keys only these act
         * (so '3' or 'e' typed never reach the bindings: no 'S' scale, no 'X' delete) */
        if (key == CU_ED_KEY_ENTER) cu_panel_commit(&a->panel, d);
        else if (key == CU_ED_KEY_ESCAPE) cu_panel_cancel(&a->panel);
        else if (key == CU_ED_KEY_DELETE) cu_panel_backspace(&a->panel);
        return;
    }
    if (a->tool == CU_TOOL_ROTATE || a->tool == CU_TOOL_SCALE) {
        if (key == CU_ED_KEY_ESCAPE) { end_gesture(a, false); return; }
        if (key == CU_ED_KEY_ENTER) { end_gesture(a, true); return; }
    }
    if (key != CU_ED_KEY_ESCAPE) a->quit_armed_at = 0;
    if (a->button[1] && !ctrl) return; /* flying: WASD etc. are movement */
    if (ctrl && key == 'Z') {
        bool ok = shift ? cu_edoc_redo(d) : cu_edoc_undo(d);
        cu_edapp_status(a, "%s%s", shift ? "redo" : "undo", ok ? "" : ": nothing to do");
        return;
    }
    if (ctrl && key == 'Y') {
        cu_edapp_status(a, "redo%s", cu_edoc_redo(d) ? "" : ": nothing to do");
        return;
    }
    if (ctrl && key == 'S') {
        a->save_requested = true;
        return;
    }
    if (ctrl && key == 'D') {
        int i = cu_edoc_selected_index(d, 0);
        double off[3] = {i >= 0 ? cu_edoc_cloud_radius(d, i) * 2.2 : 500, 0, 0};
        cu_edapp_status(a, "%s", cu_edoc_duplicate(d, off) ? "duplicated" : "duplicate: nothing selected");
        return;
    }
    if (ctrl && key == 'A') {
        cu_edoc_select_all(d);
        return;
    }
    if (ctrl) return;
    switch (key) {
    case CU_ED_KEY_DELETE:
    case 'X':
        cu_edapp_status(a, "%s", cu_edoc_delete(d) ? "deleted" : "delete: nothing selected");
        break;
    case 'F':
        cu_edapp_frame_selection(a);
        break;
    case '[':
    case ']': { /* the time of day, ±15 min (Shift: ±1 h); docs/time_of_day.md */
        double m = (key == '[' ? -1 : 1) * (shift ? 60.0 : 15.0);
        if (cu_edoc_step_sun_time(d, m)) {
            cu_sun_time t = cu_edoc_sun_time(d);
            int mm = (int)lround(t.hours * 60.0) % (24 * 60);
            cu_edapp_status(a, "time of day %02d:%02d (%.0f N, day %d)", mm / 60, mm % 60, t.latitude, t.day);
        }
        break;
    }
    case CU_ED_KEY_TAB:
        if (!a->fly) {
            double look[3];
            cu_edapp_view(a, a->eye, look);
        } else {
            double f[3];
            forward_of(a->yaw, a->pitch, f);
            for (int k = 0; k < 3; k++) a->target[k] = a->eye[k] + f[k] * a->dist;
        }
        a->fly = !a->fly;
        cu_edapp_status(a, "%s camera", a->fly ? "free-fly" : "orbit");
        break;
    case 'R':
    case 'S':
        if (shift && key == 'S') break;
        if (cu_edoc_begin(d)) {
            a->tool = key == 'R' ? CU_TOOL_ROTATE : CU_TOOL_SCALE;
            a->press_x = a->mx;
            a->press_y = a->my;
            cu_edapp_status(a, "%s: move the mouse, click or Enter to confirm, Esc cancels",
                            key == 'R' ? "rotate" : "scale");
        }
        break;
    case 'A':
        if (shift) {
            double p[3];
            const cu_cloud_desc *t = cu_edoc_template();
            double h = d->scene.cloud_count ? d->scene.clouds[0].position[1] : 1500;
            if (!plane_point(a, a->mx, a->my, h, p)) memcpy(p, a->target, sizeof p);
            p[1] = h;
            cu_edapp_status(a, "%s", cu_edoc_add(d, t, p) ? "added a cloud" : "add failed");
        }
        break;
    case CU_ED_KEY_ESCAPE:
        if (!d->dirty || (a->quit_armed_at > 0 && a->now - a->quit_armed_at < 3.0)) {
            a->quit = true;
        } else {
            a->quit_armed_at = a->now > 0 ? a->now : 1e-9;
            cu_edapp_status(a, "UNSAVED CHANGES: Esc again quits without saving, Ctrl+S saves");
        }
        break;
    default:
        break;
    }
}

static void mouse_down(cu_edapp *a, const cu_ed_event *e) {
    cu_edoc *d = a->doc;
    a->quit_armed_at = 0;
    if (a->tool == CU_TOOL_ROTATE || a->tool == CU_TOOL_SCALE) {
        end_gesture(a, e->button == 0);
        return;
    }
    if (e->button == 1) {
        a->tool = CU_TOOL_ORBIT;
        a->press_x = e->x;
        a->press_y = e->y;
        return;
    }
    if (e->button != 0) return;
    if (cu_panel_contains(&a->panel, e->x, e->y)) {
        cu_panel_click(&a->panel, d, e->x, e->y);
        return;
    }
    if (a->panel.editing) cu_panel_commit(&a->panel, d); /* a click in the view ends the typing */
    double o[3], dir[3], t;
    cu_edapp_ray(a, e->x, e->y, o, dir);
    int i = cu_edoc_pick(d, o, dir, &t);
    a->press_x = e->x;
    a->press_y = e->y;
    a->dragged = false;
    a->pressed_on_selection = false;
    if (i < 0) {
        if (!(e->mods & CU_ED_MOD_SHIFT)) cu_edoc_select_clear(d);
        return;
    }
    const char *name = d->scene.clouds[i].name;
    if (e->mods & CU_ED_MOD_SHIFT) {
        cu_edoc_select_toggle(d, i);
        if (!cu_edoc_is_selected(d, name)) return;
    } else if (!cu_edoc_is_selected(d, name)) {
        cu_edoc_select(d, i, false);
    }
    /* grab: the hit point; the ground-plane drag moves on the horizontal plane through it */
    for (int k = 0; k < 3; k++) a->grab[k] = o[k] + t * dir[k];
    a->plane_y = a->grab[1];
    a->pressed_on_selection = true;
    if (cu_edoc_begin(d)) a->tool = (e->mods & (CU_ED_MOD_ALT | CU_ED_MOD_CTRL)) ? CU_TOOL_HEIGHT : CU_TOOL_MOVE;
}

static void mouse_move(cu_edapp *a, const cu_ed_event *e) {
    double dx = e->x - a->mx, dy = e->y - a->my;
    a->mx = e->x;
    a->my = e->y;
    switch (a->tool) {
    case CU_TOOL_ORBIT:
        a->yaw += dx * 0.005;
        a->pitch = fmax(-1.55, fmin(1.55, a->pitch - dy * 0.005));
        break;
    case CU_TOOL_MOVE: {
        double p[3];
        if (fabs(e->x - a->press_x) + fabs(e->y - a->press_y) > 2) a->dragged = true;
        if (!a->dragged) break; /* a click is not a move */
        if (plane_point(a, e->x, e->y, a->plane_y, p)) cu_edoc_live_translate(a->doc, p[0] - a->grab[0], 0, p[2] - a->grab[2]);
        break;
    }
    case CU_TOOL_HEIGHT: {
        /* metres per pixel at the grabbed point's distance */
        double eye[3], look[3];
        cu_edapp_view(a, eye, look);
        double dd = sqrt((eye[0] - a->grab[0]) * (eye[0] - a->grab[0]) + (eye[1] - a->grab[1]) * (eye[1] - a->grab[1]) +
                         (eye[2] - a->grab[2]) * (eye[2] - a->grab[2]));
        double mpp = 2 * dd * tan(a->fov * DEG / 2) / a->height;
        a->dragged = true;
        cu_edoc_live_translate(a->doc, 0, -(e->y - a->press_y) * mpp, 0);
        break;
    }
    case CU_TOOL_ROTATE:
        cu_edoc_live_rotate(a->doc, (e->x - a->press_x) * 0.5);
        break;
    case CU_TOOL_SCALE:
        cu_edoc_live_scale(a->doc, exp((e->x - a->press_x) * 0.005));
        break;
    default:
        break;
    }
}

static void mouse_up(cu_edapp *a, const cu_ed_event *e) {
    if (e->button == 1 && a->tool == CU_TOOL_ORBIT) {
        a->tool = CU_TOOL_NONE;
        return;
    }
    if (e->button == 0 && (a->tool == CU_TOOL_MOVE || a->tool == CU_TOOL_HEIGHT)) end_gesture(a, true);
}

void cu_edapp_event(cu_edapp *a, const cu_ed_event *e) {
    a->mods = e->mods;
    switch (e->type) {
    case CU_ED_KEY_DOWN:
        if (e->key >= 0 && e->key < CU_ED_KEY_COUNT) a->key[e->key] = true;
        key_down(a, e->key, e->mods);
        break;
    case CU_ED_KEY_UP:
        if (e->key >= 0 && e->key < CU_ED_KEY_COUNT) a->key[e->key] = false;
        break;
    case CU_ED_MOUSE_DOWN:
        a->mx = e->x;
        a->my = e->y;
        if (e->button >= 0 && e->button < 3) a->button[e->button] = true;
        mouse_down(a, e);
        break;
    case CU_ED_MOUSE_UP:
        if (e->button >= 0 && e->button < 3) a->button[e->button] = false;
        mouse_up(a, e);
        break;
    case CU_ED_MOUSE_MOVE:
        mouse_move(a, e);
        break;
    case CU_ED_SCROLL:
        /* over the panel the wheel scrolls its rows (3 per step), elsewhere it zooms */
        if (cu_panel_contains(&a->panel, a->mx, a->my)) cu_panel_scroll(&a->panel, (int)lround(-3 * e->y));
        else a->dist = fmax(10, a->dist * pow(0.85, e->y));
        break;
    case CU_ED_CHAR:
        cu_panel_char(&a->panel, (unsigned)e->key);
        break;
    case CU_ED_CLOSE:
        if (a->panel.editing) cu_panel_cancel(&a->panel);
        key_down(a, CU_ED_KEY_ESCAPE, 0);
        break;
    }
    if (a->panel.msg_serial != a->panel_msg_seen) {
        a->panel_msg_seen = a->panel.msg_serial;
        cu_edapp_status(a, "%s", a->panel.msg);
    }
}

void cu_edapp_update(cu_edapp *a, double dt) {
    a->now += dt;
    if (!a->button[1]) return;
    double f[3], r[3], up[3] = {0, 1, 0}, m[3] = {0, 0, 0};
    forward_of(a->yaw, a->pitch, f);
    cross(f, up, r);
    v3_norm(r);
    double sp = (a->key[CU_ED_KEY_SHIFT] ? 3000.0 : 500.0) * dt;
    for (int k = 0; k < 3; k++) {
        if (a->key['W']) m[k] += f[k];
        if (a->key['S']) m[k] -= f[k];
        if (a->key['D']) m[k] += r[k];
        if (a->key['A']) m[k] -= r[k];
    }
    if (a->key['E']) m[1] += 1;
    if (a->key['Q']) m[1] -= 1;
    double *p = a->fly ? a->eye : a->target;
    for (int k = 0; k < 3; k++) p[k] += m[k] * sp;
}
