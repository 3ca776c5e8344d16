/* scene_check.c — the scene rules a field's min/max cannot say, and the inheritance rules.
 *
 * The generic walker (engine/doc, called by scene_io.c) checks types and ranges from the tables; what is left is here:
 * a sun direction that is not zero (then normalised), an eye that differs from the look-at point,
 * near < far, camera bounds with min <= max, cloud names that are unique and safe to use as file
 * names (a bake writes files named after clouds: "../x" must not reach outside its folder), and
 * at least one ellipsoid per cloud. Also the defaults a cloud starts from (the scene's bake), and
 * the base its overrides are diffed against when saved.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "doc/doc.h"
#include "scene/scene.h"
#include "scene/scene_internal.h"
#include "solar/solar.h"

const char *cu_scene_default_text(void) { return cu_scene_default_json; }

void cu_scene_defaults(cu_scene *s) {
    cu_reflect_defaults(&cu_type_scene, s);
    /* A table default is one number per scalar, which cannot name a direction: give the sun the
     * default scene's morning direction and the camera a view that is not degenerate. */
    s->sun.direction[0] = 0.8;
    s->sun.direction[1] = 0.36;
    s->sun.direction[2] = 0.48;
    s->camera.eye[0] = -3000;
    s->camera.eye[1] = 50;
    s->camera.look[1] = 1500;
}

cu_bake_settings cu_scene_cloud_bake(const cu_scene *s, int i) {
    if (!s || i < 0 || i >= s->cloud_count) return s ? s->bake : (cu_bake_settings){0};
    const cu_cloud_desc *c = &s->clouds[i];
    cu_bake_settings b = c->has_bake ? c->bake : s->bake;
    if (c->has_phase) b.phase = c->phase;
    return b;
}

void cu_scene_element_defaults(const cu_scene *s, const cu_type *t, void *el) {
    cu_reflect_defaults(t, el);
    if (t == &cu_type_cloud) {
        /* A per-cloud "bake" inherits every key it does not give from the scene's bake. */
        cu_cloud_desc *c = el;
        c->bake = s->bake;
        c->phase = s->bake.phase;
    }
}

void cu_scene_before_field(const cu_scene *s, const cu_type *t, void *obj, const cu_field *f) {
    (void)s;
    if (t == &cu_type_cloud && f->offset == offsetof(cu_cloud_desc, phase)) {
        /* "phase" beside "bake" starts from that bake's phase (the table reads bake first). */
        cu_cloud_desc *c = obj;
        if (c->has_bake) c->phase = c->bake.phase;
    }
}

const void *cu_scene_field_base(const cu_scene *s, const cu_type *t, const void *obj, const cu_field *f) {
    if (t != &cu_type_cloud) return NULL;
    const cu_cloud_desc *c = obj;
    if (f->offset == offsetof(cu_cloud_desc, bake)) return &s->bake;
    if (f->offset == offsetof(cu_cloud_desc, phase)) return c->has_bake ? &c->bake.phase : &s->bake.phase;
    return NULL;
}

/* Names become file names in bake output: a conservative character set, no leading dot. */
static bool name_ok(const char *n) {
    if (!n[0] || n[0] == '.') return false;
    for (const char *p = n; *p; p++) {
        char ch = *p;
        bool ok = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '_' ||
                  ch == '-' || ch == '.';
        if (!ok) return false;
    }
    return true;
}


typedef struct name_sort {
    const cu_cloud_desc *clouds;
    int idx;
} name_sort;

static int cmp_name(const void *a, const void *b) {
    const name_sort *x = a, *y = b;
    int c = strcmp(x->clouds[x->idx].name, y->clouds[y->idx].name);
    if (c) return c;
    return (x->idx > y->idx) - (x->idx < y->idx);
}

static void check_unique_names(const cu_doc_check *c, const cu_scene *s) {
    if (s->cloud_count < 2) return;
    name_sort *v = malloc((size_t)s->cloud_count * sizeof *v);
    if (!v) {
        cu_doc_check_fail(c, NULL, "clouds", "out of memory");
        return;
    }
    for (int i = 0; i < s->cloud_count; i++) v[i] = (name_sort){s->clouds, i};
    qsort(v, (size_t)s->cloud_count, sizeof *v, cmp_name);
    int dup = -1, first = -1;
    for (int i = 1; i < s->cloud_count; i++)
        if (strcmp(s->clouds[v[i].idx].name, s->clouds[v[i - 1].idx].name) == 0 && (dup < 0 || v[i].idx < dup)) {
            dup = v[i].idx;
            /* v is sorted by (name, index): the run's first entry is the earliest cloud. */
            int j = i - 1;
            while (j > 0 && strcmp(s->clouds[v[j - 1].idx].name, s->clouds[v[i].idx].name) == 0) j--;
            first = v[j].idx;
        }
    free(v);
    if (dup < 0) return;
    const cu_doc_node *arr = cu_doc_check_child(c, "clouds");
    const cu_doc_node *el = arr ? cu_doc_element(arr, dup) : NULL;
    cu_doc_check ec = {c->loader, el};
    const cu_doc_node *nm = el ? cu_doc_check_child(&ec, "name") : NULL;
    char key[64];
    snprintf(key, sizeof key, "clouds[%d].name", dup);
    cu_doc_check_fail(c, nm, key, "duplicate cloud name \"%s\" (also clouds[%d])", s->clouds[dup].name, first);
}

/* The fields become clouds (scene_fields.c); a problem is reported at the key it names. */
static void expand_fields(const cu_doc_check *c, cu_scene *s) {
    char msg[300];
    int bad, sub;
    const char *key = cu_scene_fields_expand(s, &bad, &sub, msg, sizeof msg);
    if (!key) return;
    const cu_doc_node *arr = cu_doc_check_child(c, "fields");
    const cu_doc_node *el = arr ? cu_doc_element(arr, bad) : NULL;
    cu_doc_check ec = {c->loader, el};
    const cu_doc_node *at = el;
    char path[96];
    if (strcmp(key, "templates") == 0) {
        const cu_doc_node *ta = el ? cu_doc_check_child(&ec, "templates") : NULL;
        const cu_doc_node *te = ta ? cu_doc_element(ta, sub) : NULL;
        cu_doc_check tc = {c->loader, te};
        at = te ? cu_doc_check_child(&tc, "cloud") : NULL;
        snprintf(path, sizeof path, "fields[%d].templates[%d].cloud", bad, sub);
    } else {
        if (key[0] && el) at = cu_doc_check_child(&ec, key);
        if (!at) at = el;
        snprintf(path, sizeof path, "fields[%d]%s%s", bad, key[0] ? "." : "", key);
    }
    cu_doc_check_fail(c, at, path, "%s", msg);
}


const char *cu_bake_rules_problem(int orders, int ms_photons, bool ms_flux, int photon_side, char *msg, size_t cap) {
    /* the reference pattern goes to CU_BAKE_MAX_PATTERN_ORDERS; photon tracing to the table's max */
    if (orders > CU_BAKE_MAX_PATTERN_ORDERS && ms_photons <= 0) {
        snprintf(msg, cap, "orders %d: the reference pattern goes to %d (more needs bake.ms_photons)", orders,
                 CU_BAKE_MAX_PATTERN_ORDERS);
        return "orders";
    }
    if (ms_photons > 0 && photon_side > CU_BAKE_MAX_PHOTON_SIDE) {
        snprintf(msg, cap, "ms_photons traces on a grid of %d cells a side; at most %d (set bake.ms_voxels)",
                 photon_side, CU_BAKE_MAX_PHOTON_SIDE);
        return "ms_voxels";
    }
    if (ms_flux && ms_photons <= 0) {
        snprintf(msg, cap, "ms_phase \"flux\" needs bake.ms_photons > 0 (the flux comes from the photons)");
        return "ms_phase";
    }
    return NULL;
}

const char *cu_bake_settings_problem(const cu_bake_settings *b, char *msg, size_t cap) {
    int side = b->ms_voxels > 0 && b->ms_voxels < b->voxels ? b->ms_voxels : b->voxels;
    const char *key = cu_bake_rules_problem(b->orders, b->ms_photons, b->ms_phase == CU_MS_FLUX, side, msg, cap);
    if (key) return key;
    if (b->ms_phase == CU_MS_VIEWS && b->ms_photons == 0) {
        snprintf(msg, cap, "ms_phase \"views\" needs bake.ms_photons > 0 (the tallies come from the photons)");
        return "ms_phase";
    }
    if (b->ms_phase == CU_MS_VIEWS && b->views + 1 > CU_BAKE_MAX_VIEW_TALLIES) {
        snprintf(msg, cap, "ms_phase \"views\" tallies every ring view and the under view: at most %d views",
                 CU_BAKE_MAX_VIEW_TALLIES - 1);
        return "views";
    }
    if (b->ms_phase == CU_MS_VIEWS && b->ms_peak != CU_MS_PEAK_NONE) {
        snprintf(msg, cap, "ms_peak: the per-view tallies (ms_phase \"views\") keep the whole peak already");
        return "ms_peak";
    }
    if (b->ms_peak != CU_MS_PEAK_NONE && b->ms_photons == 0) {
        snprintf(msg, cap, "ms_peak needs bake.ms_photons > 0 (the photons carry the scaled medium)");
        return "ms_peak";
    }
    if (b->ms_cell > 0 && (b->ms_photons == 0 || b->ms_voxels == 0)) {
        snprintf(msg, cap, "ms_cell refines the photons' grid of bake.ms_voxels cells: needs ms_voxels and ms_photons > 0");
        return "ms_cell";
    }
    return NULL;
}

void cu_scene_validate(const cu_doc_check *c, const cu_type *t, void *obj) {
    if (t == &cu_type_sun) {
        cu_sun *sun = obj;
        double *d = sun->direction;
        if (sun->has_time) {
            /* The time of day sets the direction (docs/scene.md "sun.time"); a direction beside it
             * (as in a saved file) is the same one, recomputed. */
            cu_solar at;
            if (!cu_solar_at(sun->time.hours, sun->time.latitude, sun->time.day, &at)) {
                cu_doc_check_fail(c, cu_doc_check_child(c, "time"), "time", "sun time out of range");
                return;
            }
            for (int i = 0; i < 3; i++) d[i] = at.direction[i];
            return;
        }
        double l = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        if (!cu_doc_check_child(c, "direction")) {
            cu_doc_check_fail(c, NULL, "direction", "the sun needs a direction (or a time)");
            return;
        }
        if (!(l > 1e-12) || !isfinite(l)) {
            cu_doc_check_fail(c, cu_doc_check_child(c, "direction"), "direction", "sun direction must not be zero");
            return;
        }
        /* Already unit (as in a saved file): leave the bits alone so load → save is a fixed point. */
        if (fabs(l - 1.0) > 4 * 2.220446049250313e-16)
            for (int i = 0; i < 3; i++) d[i] /= l;
    } else if (t == &cu_type_camera) {
        cu_camera_desc *cam = obj;
        if (cam->eye[0] == cam->look[0] && cam->eye[1] == cam->look[1] && cam->eye[2] == cam->look[2])
            cu_doc_check_fail(c, cu_doc_check_child(c, "look"), "look", "look must differ from eye");
        else if (!(cam->near_plane < cam->far_plane))
            cu_doc_check_fail(c, cu_doc_check_child(c, "far"), "far", "far (%g) must be greater than near (%g)",
                                cam->far_plane, cam->near_plane);
    } else if (t == &cu_type_camera_bounds) {
        cu_camera_bounds *b = obj;
        for (int i = 0; i < 3; i++)
            if (!(b->min[i] <= b->max[i])) {
                cu_doc_check_fail(c, cu_doc_check_child(c, "max"), "max",
                                    "bounds max[%d] (%g) is below min[%d] (%g)", i, b->max[i], i, b->min[i]);
                return;
            }
    } else if (t == &cu_type_cloud) {
        cu_cloud_desc *cl = obj;
        if (!name_ok(cl->name)) {
            cu_doc_check_fail(c, cu_doc_check_child(c, "name"), "name",
                                "cloud name \"%s\" must be 1-63 characters from A-Z a-z 0-9 _ - . and not start with '.'",
                                cl->name);
            return;
        }
        if (cl->ellipsoid_count < 1)
            cu_doc_check_fail(c, cu_doc_check_child(c, "ellipsoids"), "ellipsoids",
                                "a cloud needs at least one ellipsoid");
    } else if (t == &cu_type_bake) {
        char msg[200];
        const char *key = cu_bake_settings_problem(obj, msg, sizeof msg);
        if (key) cu_doc_check_fail(c, cu_doc_check_child(c, key), key, "%s", msg);
    } else if (t == &cu_type_scene) {
        check_unique_names(c, obj);
        expand_fields(c, obj);
    }
}
