/* script.c — parse and validate playthrough scripts (script.h, docs/playthrough.md), the camera
 * path, and the scene edits actions make.
 *
 * Validation happens at load, before anything runs: every key is checked for kind and range,
 * unknown keys are errors (a typo in a test script must not silently disable an assertion), and
 * the reflected "set" objects are tried on a scratch struct so their keys and ranges fail at load
 * with a position too. Only what depends on the scene (cloud names, ellipsoid indices) is checked
 * when the step runs; it still fails with exit 2 and the step's position.
 */
#include "playthrough/script.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/cmath.h"
#include "core/util.h"

static const char *g_kind_names[CU_PLAY_STEP_KIND_COUNT] = {
    "sun", "move_cloud", "add_cloud", "remove_cloud", "edit_cloud", "bake_setting", "wait_bakes", "screenshot",
    "image", "no_popping", "bakes_done", "frame_time", "metric"};

const char *cu_play_step_kind_name(cu_play_step_kind k) {
    return (unsigned)k < CU_PLAY_STEP_KIND_COUNT ? g_kind_names[k] : "?";
}

bool cu_play_step_is_assertion(cu_play_step_kind k) { return k >= CU_PLAY_ASSERT_IMAGE && k < CU_PLAY_STEP_KIND_COUNT; }

const char *cu_play_cmp_name(cu_play_cmp c) {
    static const char *n[] = {"<", "<=", ">", ">=", "=="};
    return (unsigned)c < 5 ? n[c] : "?";
}

bool cu_play_cmp_holds(cu_play_cmp c, double m, double v, double tol) {
    if (!isfinite(m)) return false;
    switch (c) {
    case CU_CMP_LT: return m < v;
    case CU_CMP_LE: return m <= v;
    case CU_CMP_GT: return m > v;
    case CU_CMP_GE: return m >= v;
    case CU_CMP_EQ: return fabs(m - v) <= tol;
    }
    return false;
}

/* ------------------------------------------------------------------------------------------ */
/* Readers: each marks what it consumed; check_unknown reports the rest.                        */

typedef struct rd {
    cu_doc *doc;
    cu_error *err;
    bool failed;
    cu_path_policy paths;   /* of the "scene" and "golden" names */
} rd;

static bool fail(rd *r, const cu_doc_node *n, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static bool fail(rd *r, const cu_doc_node *n, const char *fmt, ...) {
    if (r->failed) return false;
    r->failed = true;
    char what[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    cu_doc_fail(r->doc, n, r->err, "%s", what);
    return false;
}

static bool want_kind(rd *r, const cu_doc_node *n, cu_doc_kind k, const char *key) {
    if (n->kind == k) return true;
    return fail(r, n, "\"%s\" must be %s, not %s", key, cu_doc_kind_name(k), cu_doc_kind_name(n->kind));
}

/* Optional number in [lo, hi]; returns false only on error. */
static bool get_num(rd *r, cu_doc_node *obj, const char *key, double lo, double hi, double *out, bool required) {
    cu_doc_node *n = cu_doc_get(obj, key);
    if (!n) {
        if (required) return fail(r, obj, "missing \"%s\"", key);
        return true;
    }
    if (!want_kind(r, n, CU_DOC_NUMBER, key)) return false;
    if (!(n->num >= lo && n->num <= hi)) return fail(r, n, "\"%s\" = %g is outside [%g, %g]", key, n->num, lo, hi);
    *out = n->num;
    return true;
}

static bool get_vec(rd *r, cu_doc_node *obj, const char *key, int count, double lim, double *out, bool required,
                    bool *present) {
    cu_doc_node *n = cu_doc_get(obj, key);
    if (present) *present = n != NULL;
    if (!n) {
        if (required) return fail(r, obj, "missing \"%s\"", key);
        return true;
    }
    if (n->kind != CU_DOC_ARRAY || n->count != count)
        return fail(r, n, "\"%s\" must be an array of %d numbers", key, count);
    int i = 0;
    for (cu_doc_node *e = n->child; e; e = e->next, i++) {
        if (e->kind != CU_DOC_NUMBER) return fail(r, e, "\"%s\"[%d] must be a number", key, i);
        if (!(fabs(e->num) <= lim)) return fail(r, e, "\"%s\"[%d] = %g is outside [%g, %g]", key, i, e->num, -lim, lim);
        out[i] = e->num;
    }
    return true;
}

static bool get_str(rd *r, cu_doc_node *obj, const char *key, char *out, size_t cap, bool required) {
    cu_doc_node *n = cu_doc_get(obj, key);
    if (!n) {
        if (required) return fail(r, obj, "missing \"%s\"", key);
        return true;
    }
    if (!want_kind(r, n, CU_DOC_STRING, key)) return false;
    if (strlen(n->str) >= cap) return fail(r, n, "\"%s\" is longer than %zu bytes", key, cap - 1);
    if (required && !n->str[0]) return fail(r, n, "\"%s\" must not be empty", key);
    snprintf(out, cap, "%s", n->str);
    return true;
}

static bool check_unknown(rd *r, const cu_doc_node *obj, const char *what) {
    if (r->failed || !obj || obj->kind != CU_DOC_OBJECT) return !r->failed;
    for (const cu_doc_node *m = obj->child; m; m = m->next)
        if (!m->used) {
            char where[600];
            cu_doc_where(r->doc, m, true, where, sizeof where);
            r->failed = true;
            cu_error_set(r->err, CU_EXIT_INPUT, "%s: unknown key \"%s\" in %s", where, m->key, what);
            return false;
        }
    return true;
}

/* ------------------------------------------------------------------------------------------ */
/* Reflected sets                                                                              */

static bool set_scalar(const cu_field *f, void *obj, int i, double v) { return cu_reflect_set_number(f, obj, i, v); }

cu_status cu_play_apply_set(const cu_doc *doc, const cu_doc_node *set, const cu_type *t, void *obj, cu_error *err) {
    if (!set) return 0;
    if (set->kind != CU_DOC_OBJECT) return cu_doc_fail(doc, set, err, "\"set\" must be an object");
    for (const cu_doc_node *m = set->child; m; m = m->next) {
        const cu_field *f = cu_reflect_field(t, m->key);
        if (!f || (f->flags & CU_FIELD_NOSAVE)) {
            char where[600];
            cu_doc_where(doc, m, true, where, sizeof where);
            cu_error_set(err, CU_EXIT_INPUT, "%s: %s has no key \"%s\"", where, t->name, m->key);
            return CU_EXIT_INPUT;
        }
        switch (f->type) {
        case CU_F_STRUCT:
            if (cu_play_apply_set(doc, m, f->sub, cu_reflect_ptr(f, obj), err)) return CU_EXIT_INPUT;
            if (f->flags & CU_FIELD_PRESENCE && f->present_offset)
                *(bool *)((char *)obj + f->present_offset) = true;
            break;
        case CU_F_ENUM: {
            if (m->kind != CU_DOC_STRING) return cu_doc_fail(doc, m, err, "\"%s\" must be a string", m->key);
            int v = cu_reflect_enum_value(f->enums, m->str);
            if (v < 0) return cu_doc_fail(doc, m, err, "\"%s\": unknown value \"%s\"", m->key, m->str);
            *(int *)cu_reflect_ptr(f, obj) = v;
            break;
        }
        case CU_F_BOOL:
            if (m->kind != CU_DOC_BOOL) return cu_doc_fail(doc, m, err, "\"%s\" must be true or false", m->key);
            *(bool *)cu_reflect_ptr(f, obj) = m->boolean;
            break;
        case CU_F_I32: case CU_F_U32: case CU_F_U64: case CU_F_F32: case CU_F_F64: {
            double v[16];
            int n = f->count;
            if (n > 16) return cu_doc_fail(doc, m, err, "\"%s\" cannot be set from a script", m->key);
            if (n == 1) {
                if (m->kind != CU_DOC_NUMBER) return cu_doc_fail(doc, m, err, "\"%s\" must be a number", m->key);
                v[0] = m->num;
            } else {
                if (m->kind != CU_DOC_ARRAY || m->count != n)
                    return cu_doc_fail(doc, m, err, "\"%s\" must be an array of %d numbers", m->key, n);
                int i = 0;
                for (const cu_doc_node *e = m->child; e; e = e->next, i++) {
                    if (e->kind != CU_DOC_NUMBER) return cu_doc_fail(doc, e, err, "\"%s\"[%d] must be a number", m->key, i);
                    v[i] = e->num;
                }
            }
            bool integer = f->type == CU_F_I32 || f->type == CU_F_U32 || f->type == CU_F_U64;
            for (int i = 0; i < n; i++) {
                if (integer && v[i] != floor(v[i]))
                    return cu_doc_fail(doc, m, err, "\"%s\" must be an integer", m->key);
                if (!cu_reflect_in_range(f, v[i]))
                    return cu_doc_fail(doc, m, err, "\"%s\" = %g is outside [%g, %g]", m->key, v[i], f->min, f->max);
            }
            if (f->flags & CU_FIELD_UNIT) {
                double l = 0;
                for (int i = 0; i < n; i++) l += v[i] * v[i];
                l = sqrt(l);
                if (!(l > 1e-12)) return cu_doc_fail(doc, m, err, "\"%s\" must not be the zero vector", m->key);
                for (int i = 0; i < n; i++) v[i] /= l;
            }
            for (int i = 0; i < n; i++)
                if (!set_scalar(f, obj, i, v[i])) return cu_doc_fail(doc, m, err, "\"%s\" cannot be set", m->key);
            break;
        }
        default:
            return cu_doc_fail(doc, m, err, "\"%s\" cannot be set from a script (use the step made for it)", m->key);
        }
    }
    return 0;
}

/* Try a set on a scratch struct of type t (defaults), so bad keys fail at load. */
static bool dry_set(rd *r, const cu_doc_node *set, const cu_type *t) {
    if (!set) return true;
    void *tmp = calloc(1, t->size);
    if (!tmp) return fail(r, set, "out of memory");
    cu_reflect_defaults(t, tmp);
    cu_status st = cu_play_apply_set(r->doc, set, t, tmp, r->err);
    cu_reflect_free(t, tmp);
    free(tmp);
    if (st) r->failed = true;
    return !st;
}

static void mark_all_used(cu_doc_node *n) {
    for (; n; n = n->next) {
        n->used = true;
        mark_all_used(n->child);
    }
}

/* The add_cloud object is read by the scene loader itself (same keys, defaults, ranges and
 * messages as a scene file): a copy of the script with every byte outside the object blanked
 * (newlines kept, so line and column stay those of the script) and a scene wrapper written into
 * blank positions before and after it. */
static bool parse_cloud(rd *r, const cu_doc_node *obj, cu_cloud_desc *out) {
    if (obj->kind != CU_DOC_OBJECT) return fail(r, obj, "\"cloud\" must be an object (a scene-file cloud)");
    static const char *pre[] = {"{", "\"version\"", ":", "1", ",", "\"sun\"", ":", "{", "\"direction\"", ":", "[", "0",
                                ",", "1", ",", "0", "]", "}", ",", "\"camera\"", ":", "{", "\"eye\"", ":", "[", "0", ",",
                                "0", ",", "0", "]", ",", "\"look\"", ":", "[", "1", ",", "0", ",", "0", "]", "}", ",",
                                "\"clouds\"", ":", "["};
    size_t len = r->doc->len;
    char *t = malloc(len + 1);
    if (!t) return fail(r, obj, "out of memory");
    for (size_t i = 0; i < len; i++) t[i] = r->doc->text[i] == '\n' ? '\n' : ' ';
    t[len] = 0;
    memcpy(t + obj->off, r->doc->text + obj->off, obj->end - obj->off);
    /* the wrapper's tokens go into blank runs before the object, never across a newline */
    size_t k = 0, np = sizeof pre / sizeof pre[0], i = 0;
    while (k < np && i < obj->off) {
        size_t run = 0;
        while (i + run < obj->off && t[i + run] != '\n') run++;
        size_t tl = strlen(pre[k]);
        if (run >= tl) {
            memcpy(t + i, pre[k], tl);
            i += tl;
            k++;
        } else {
            i += run + 1;
        }
    }
    bool closed = false;
    for (size_t j = obj->end; j + 1 < len; j++)
        if (t[j] != '\n' && t[j + 1] != '\n') {
            t[j] = ']';
            t[j + 1] = '}';
            closed = true;
            break;
        }
    if (k < np || !closed) {
        free(t);
        return fail(r, obj, "cannot place the cloud object (too little text around it)");
    }
    cu_scene sc;
    cu_error e = {0};
    cu_status st = cu_scene_load_memory(&sc, t, len, r->doc->name, &e);
    free(t);
    if (st) {
        r->failed = true;
        *r->err = e;
        return false;
    }
    bool ok = sc.cloud_count == 1 && cu_reflect_copy(&cu_type_cloud, out, &sc.clouds[0]);
    cu_scene_free(&sc);
    if (!ok) return fail(r, obj, "cannot read the cloud");
    return true;
}

/* ------------------------------------------------------------------------------------------ */
/* Steps                                                                                       */

static int kind_of(const char *s, bool assertion) {
    for (int k = 0; k < CU_PLAY_STEP_KIND_COUNT; k++)
        if (cu_play_step_is_assertion((cu_play_step_kind)k) == assertion && strcmp(s, g_kind_names[k]) == 0) return k;
    return -1;
}

static bool parse_step(rd *r, cu_play_script *s, cu_doc_node *o, cu_play_step *st) {
    if (o->kind != CU_DOC_OBJECT) return fail(r, o, "a step must be an object");
    cu_doc_where(r->doc, o, false, st->where, sizeof st->where);
    st->ellipsoid = -1;
    cu_doc_node *dn = cu_doc_get(o, "do"), *an = cu_doc_get(o, "assert");
    if (!!dn == !!an) return fail(r, o, "a step has exactly one of \"do\" (an action) and \"assert\" (an assertion)");
    cu_doc_node *kn = dn ? dn : an;
    if (!want_kind(r, kn, CU_DOC_STRING, dn ? "do" : "assert")) return false;
    int k = kind_of(kn->str, an != NULL);
    if (k < 0)
        return fail(r, kn, dn ? "unknown action \"%s\" (sun, move_cloud, add_cloud, remove_cloud, edit_cloud, "
                                "bake_setting, wait_bakes, screenshot)"
                              : "unknown assertion \"%s\" (image, no_popping, bakes_done, frame_time, metric)",
                    kn->str);
    st->kind = (cu_play_step_kind)k;
    snprintf(st->name, sizeof st->name, "%s#%d", kn->str, st->index);
    if (!get_str(r, o, "name", st->name, sizeof st->name, false)) return false;
    if (!get_num(r, o, "t", 0, 1e6, &st->t, true)) return false;
    st->until = st->t;
    bool interval = st->kind == CU_PLAY_ASSERT_NO_POP || st->kind == CU_PLAY_ASSERT_FRAME ||
                    (st->kind == CU_PLAY_ASSERT_METRIC && cu_doc_get(o, "until"));
    if (interval) {
        st->until = s->duration > 0 ? s->duration : 1e6;
        cu_doc_node *un = cu_doc_get(o, "until");
        if (un) {
            if (!want_kind(r, un, CU_DOC_NUMBER, "until")) return false;
            if (!(un->num >= st->t && un->num <= 1e6)) return fail(r, un, "\"until\" must be >= \"t\" (%g)", st->t);
            st->until = un->num;
        } else {
            st->until = -1; /* resolved to the duration */
        }
    }
    switch (st->kind) {
    case CU_PLAY_SUN: {
        if (!get_vec(r, o, "direction", 3, 1e6, st->direction, false, &st->has_direction)) return false;
        double az = 0, el = 0;
        bool has_az = cu_doc_get(o, "azimuth") != NULL, has_el = cu_doc_get(o, "elevation") != NULL;
        if (!get_num(r, o, "azimuth", -360, 720, &az, false) || !get_num(r, o, "elevation", -90, 90, &el, false))
            return false;
        if (has_az != has_el) return fail(r, o, "\"azimuth\" and \"elevation\" go together");
        if (has_az && st->has_direction) return fail(r, o, "give \"direction\" or \"azimuth\"/\"elevation\", not both");
        cu_doc_node *un = cu_doc_get(o, "until");
        if (un) { /* a sun path: azimuth/elevation to to_azimuth/to_elevation over [t, until] */
            double az1 = 0, el1 = 0;
            if (!has_az) return fail(r, un, "a sun path (\"until\") needs \"azimuth\" and \"elevation\"");
            if (!want_kind(r, un, CU_DOC_NUMBER, "until")) return false;
            if (!(un->num > st->t && un->num <= 1e6)) return fail(r, un, "\"until\" must be > \"t\" (%g)", st->t);
            if (!get_num(r, o, "to_azimuth", -360, 720, &az1, true) || !get_num(r, o, "to_elevation", -90, 90, &el1, true))
                return false;
            st->until = un->num;
            st->sun_path = true;
            st->azimuth[0] = az;
            st->azimuth[1] = az1;
            st->elevation[0] = el;
            st->elevation[1] = el1;
        }
        if (has_az) {
            st->direction[0] = cos(el * CU_DEG) * cos(az * CU_DEG);
            st->direction[1] = sin(el * CU_DEG);
            st->direction[2] = cos(el * CU_DEG) * sin(az * CU_DEG);
            st->has_direction = true;
        }
        if (st->has_direction) {
            double l = sqrt(st->direction[0] * st->direction[0] + st->direction[1] * st->direction[1] +
                            st->direction[2] * st->direction[2]);
            if (!(l > 1e-9)) return fail(r, o, "the sun direction must not be the zero vector");
            for (int i = 0; i < 3; i++) st->direction[i] /= l;
        }
        if (!get_vec(r, o, "irradiance", 3, 1e6, st->irradiance, false, &st->has_irradiance)) return false;
        if (st->has_irradiance)
            for (int i = 0; i < 3; i++)
                if (st->irradiance[i] < 0) return fail(r, cu_doc_get(o, "irradiance"), "irradiance must be >= 0");
        if (!st->has_direction && !st->has_irradiance) return fail(r, o, "\"sun\" needs \"direction\", \"azimuth\"/\"elevation\" or \"irradiance\"");
        break;
    }
    case CU_PLAY_MOVE_CLOUD: {
        if (!get_str(r, o, "cloud", st->cloud, sizeof st->cloud, true)) return false;
        bool to = false, by = false;
        if (!get_vec(r, o, "to", 3, 1e7, st->vec, false, &to)) return false;
        if (!to && !get_vec(r, o, "by", 3, 1e7, st->vec, false, &by)) return false;
        if (to == by) return fail(r, o, "\"move_cloud\" needs exactly one of \"to\" and \"by\"");
        st->relative = by;
        break;
    }
    case CU_PLAY_ADD_CLOUD: {
        cu_doc_node *c = cu_doc_get(o, "cloud");
        if (!c) return fail(r, o, "missing \"cloud\" (a scene-file cloud object)");
        mark_all_used(c->child);
        if (!parse_cloud(r, c, &st->add)) return false;
        st->has_add = true;
        snprintf(st->cloud, sizeof st->cloud, "%s", st->add.name);
        if (!st->cloud[0]) return fail(r, c, "the added cloud needs a \"name\"");
        break;
    }
    case CU_PLAY_REMOVE_CLOUD:
        if (!get_str(r, o, "cloud", st->cloud, sizeof st->cloud, true)) return false;
        break;
    case CU_PLAY_EDIT_CLOUD: {
        if (!get_str(r, o, "cloud", st->cloud, sizeof st->cloud, true)) return false;
        cu_doc_node *set = cu_doc_get(o, "set"), *es = cu_doc_get(o, "ellipsoid_set");
        if (set) {
            mark_all_used(set->child);
            if (!dry_set(r, set, &cu_type_cloud)) return false;
            for (const cu_doc_node *m = set->child; m; m = m->next)
                if (!strcmp(m->key, "name")) return fail(r, m, "a cloud's name cannot be edited");
        }
        double ei = -1;
        if (!get_num(r, o, "ellipsoid", 0, CU_MAX_ELLIPSOIDS - 1, &ei, es != NULL)) return false;
        if (ei != floor(ei)) return fail(r, cu_doc_get(o, "ellipsoid"), "\"ellipsoid\" must be an integer index");
        st->ellipsoid = (int)ei;
        if (es) {
            mark_all_used(es->child);
            if (!dry_set(r, es, &cu_type_ellipsoid)) return false;
        } else if (st->ellipsoid >= 0) {
            return fail(r, o, "\"ellipsoid\" without \"ellipsoid_set\"");
        }
        if (!set && !es) return fail(r, o, "\"edit_cloud\" needs \"set\" and/or \"ellipsoid_set\"");
        st->set.obj = set;
        st->ellipsoid_set.obj = es;
        break;
    }
    case CU_PLAY_BAKE_SETTING: {
        if (!get_str(r, o, "cloud", st->cloud, sizeof st->cloud, false)) return false;
        cu_doc_node *set = cu_doc_get(o, "set");
        if (!set) return fail(r, o, "missing \"set\" (bake keys, as in a scene's \"bake\")");
        mark_all_used(set->child);
        if (!dry_set(r, set, &cu_type_bake)) return false;
        st->set.obj = set;
        break;
    }
    case CU_PLAY_WAIT_BAKES:
        st->timeout = 60;
        if (!get_num(r, o, "timeout", 0, 86400, &st->timeout, false)) return false;
        break;
    case CU_PLAY_SCREENSHOT: {
        if (!get_str(r, o, "file", st->file, sizeof st->file, true)) return false;
        for (const char *c = st->file; *c; c++)
            if (!((*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z') || (*c >= '0' && *c <= '9') || *c == '_' ||
                  *c == '-' || *c == '.'))
                return fail(r, cu_doc_get(o, "file"), "\"file\" is a plain name ([A-Za-z0-9_.-], no folders)");
        break;
    }
    case CU_PLAY_ASSERT_IMAGE: {
        if (!get_str(r, o, "golden", st->file, sizeof st->file, true)) return false;
        cu_error pe = {0}; /* relative to the script's folder, inside the asset root */
        if (cu_path_resolve_in(r->paths.assets_dir, s->dir[0] ? s->dir : NULL, st->file, "script", !r->paths.contained,
                               st->golden, sizeof st->golden, &pe))
            return fail(r, cu_doc_get(o, "golden"), "\"golden\": %s", pe.msg);
        snprintf(st->metric, sizeof st->metric, "mae");
        if (!get_str(r, o, "metric", st->metric, sizeof st->metric, false)) return false;
        if (strcmp(st->metric, "mae") && strcmp(st->metric, "psnr"))
            return fail(r, cu_doc_get(o, "metric"), "\"metric\" is \"mae\" (mean absolute difference) or \"psnr\"");
        bool psnr = !strcmp(st->metric, "psnr");
        if (!get_num(r, o, psnr ? "min" : "max", 0, psnr ? 1000 : 1, &st->tolerance, true)) return false;
        break;
    }
    case CU_PLAY_ASSERT_NO_POP: {
        if (!get_num(r, o, "max_change", 0, 1, &st->max_change, false)) return false;
        if (!get_num(r, o, "max_ratio", 1, 1e6, &st->max_ratio, false)) return false;
        if (st->max_change <= 0 && st->max_ratio <= 0) return fail(r, o, "\"no_popping\" needs \"max_change\" and/or \"max_ratio\"");
        char px[16] = "clouds";
        if (!get_str(r, o, "pixels", px, sizeof px, false)) return false;
        if (strcmp(px, "clouds") && strcmp(px, "frame"))
            return fail(r, cu_doc_get(o, "pixels"), "\"pixels\" is \"clouds\" or \"frame\"");
        st->whole_frame = !strcmp(px, "frame");
        break;
    }
    case CU_PLAY_ASSERT_BAKES:
        break;
    case CU_PLAY_ASSERT_FRAME: {
        if (!get_num(r, o, "max_ms", 0, 1e7, &st->budget_ms, true)) return false;
        char clk[16] = "cpu", stat[16] = "max";
        if (!get_str(r, o, "clock", clk, sizeof clk, false) || !get_str(r, o, "stat", stat, sizeof stat, false))
            return false;
        if (strcmp(clk, "cpu") && strcmp(clk, "wall")) return fail(r, cu_doc_get(o, "clock"), "\"clock\" is \"cpu\" or \"wall\"");
        if (strcmp(stat, "max") && strcmp(stat, "mean")) return fail(r, cu_doc_get(o, "stat"), "\"stat\" is \"max\" or \"mean\"");
        st->wall = !strcmp(clk, "wall");
        st->mean = !strcmp(stat, "mean");
        break;
    }
    case CU_PLAY_ASSERT_METRIC: {
        if (!get_str(r, o, "metric", st->metric, sizeof st->metric, true)) return false;
        char op[8] = "";
        if (!get_str(r, o, "op", op, sizeof op, true)) return false;
        static const char *ops[] = {"<", "<=", ">", ">=", "=="};
        int oi = -1;
        for (int i = 0; i < 5; i++)
            if (!strcmp(op, ops[i])) oi = i;
        if (oi < 0) return fail(r, cu_doc_get(o, "op"), "\"op\" is one of <, <=, >, >=, ==");
        st->cmp = (cu_play_cmp)oi;
        if (!get_num(r, o, "value", -1e300, 1e300, &st->tolerance, true)) return false;
        st->eq_tol = 1e-9;
        if (!get_num(r, o, "tolerance", 0, 1e300, &st->eq_tol, false)) return false;
        st->every_frame = interval;
        break;
    }
    default:
        break;
    }
    return check_unknown(r, o, g_kind_names[st->kind]);
}

/* ------------------------------------------------------------------------------------------ */
/* The script                                                                                  */

static bool parse_camera(rd *r, cu_play_script *s, cu_doc_node *c) {
    if (!want_kind(r, c, CU_DOC_OBJECT, "camera")) return false;
    cu_doc_node *keys = cu_doc_get(c, "keys"), *orbit = cu_doc_get(c, "orbit");
    if (!!keys == !!orbit) return fail(r, c, "\"camera\" has exactly one of \"keys\" and \"orbit\"");
    if (keys) {
        if (!want_kind(r, keys, CU_DOC_ARRAY, "keys")) return false;
        if (keys->count < 1) return fail(r, keys, "\"keys\" needs at least one keyframe");
        s->keys = calloc((size_t)keys->count, sizeof *s->keys);
        if (!s->keys) return fail(r, keys, "out of memory");
        s->camera = CU_PLAY_CAMERA_KEYS;
        for (cu_doc_node *k = keys->child; k; k = k->next) {
            if (!want_kind(r, k, CU_DOC_OBJECT, "keys[]")) return false;
            cu_play_key *K = &s->keys[s->key_count];
            if (!get_num(r, k, "t", 0, 1e6, &K->t, true) || !get_vec(r, k, "eye", 3, 1e7, K->eye, true, NULL) ||
                !get_vec(r, k, "look", 3, 1e7, K->look, true, NULL) || !check_unknown(r, k, "a camera key"))
                return false;
            if (s->key_count > 0 && !(K->t > s->keys[s->key_count - 1].t))
                return fail(r, cu_doc_get(k, "t"), "keyframe times must increase (%g after %g)", K->t,
                            s->keys[s->key_count - 1].t);
            double d = 0;
            for (int i = 0; i < 3; i++) d += (K->look[i] - K->eye[i]) * (K->look[i] - K->eye[i]);
            if (!(d > 1e-6)) return fail(r, k, "\"look\" must differ from \"eye\"");
            s->key_count++;
        }
    } else {
        if (!want_kind(r, orbit, CU_DOC_OBJECT, "orbit")) return false;
        cu_play_orbit *o = &s->orbit;
        s->camera = CU_PLAY_CAMERA_ORBIT;
        bool has_center = false;
        if (!get_vec(r, orbit, "center", 3, 1e7, o->center, false, &has_center)) return false;
        if (!get_str(r, orbit, "cloud", o->cloud, sizeof o->cloud, false)) return false;
        if (has_center == (o->cloud[0] != 0)) return fail(r, orbit, "\"orbit\" has exactly one of \"center\" and \"cloud\"");
        o->to_deg = 360;
        o->t1 = -1;
        if (!get_num(r, orbit, "radius", 1e-3, 1e7, &o->radius, true) ||
            !get_num(r, orbit, "height", -1e7, 1e7, &o->height, true) ||
            !get_num(r, orbit, "from", -1e5, 1e5, &o->from_deg, false) ||
            !get_num(r, orbit, "to", -1e5, 1e5, &o->to_deg, false) ||
            !get_num(r, orbit, "t0", 0, 1e6, &o->t0, false) || !get_num(r, orbit, "t1", 0, 1e6, &o->t1, false) ||
            !get_vec(r, orbit, "look", 3, 1e7, o->look, false, &o->has_look) || !check_unknown(r, orbit, "an orbit"))
            return false;
        if (o->t1 >= 0 && !(o->t1 > o->t0)) return fail(r, orbit, "\"t1\" must be greater than \"t0\"");
    }
    return check_unknown(r, c, "\"camera\"");
}

static cu_status parse(cu_play_script *s, const cu_path_policy *paths, cu_error *err) {
    rd r = {.doc = &s->doc, .err = err, .paths = paths ? *paths : (cu_path_policy){0}};
    cu_doc_node *root = s->doc.root;
    if (root->kind != CU_DOC_OBJECT) return cu_doc_fail(&s->doc, root, err, "a script is a JSON object");
    double version = 0;
    if (!get_num(&r, root, "version", 1, 1e6, &version, true)) return CU_EXIT_INPUT;
    if (version != CU_PLAY_SCRIPT_VERSION)
        return cu_doc_fail(&s->doc, cu_doc_get(root, "version"), err, "script version %g is not supported (this build reads %d)",
                          version, CU_PLAY_SCRIPT_VERSION);
    s->version = (int)version;
    if (!get_str(&r, root, "name", s->name, sizeof s->name, false)) return CU_EXIT_INPUT;
    for (const char *ch = s->name; *ch; ch++) /* it names the default output folder */
        if (!((*ch >= 'a' && *ch <= 'z') || (*ch >= 'A' && *ch <= 'Z') || (*ch >= '0' && *ch <= '9') || *ch == '_' ||
              *ch == '-' || (*ch == '.' && ch != s->name)))
            return cu_doc_fail(&s->doc, cu_doc_get(root, "name"), err, "\"name\" is a plain name ([A-Za-z0-9_.-], not starting with '.')");
    char scene[1024] = "";
    if (!get_str(&r, root, "scene", scene, sizeof scene, true)) return CU_EXIT_INPUT;
    cu_error pe = {0}; /* relative to the script's folder, inside the asset root */
    if (!strcmp(scene, "default")) snprintf(s->scene, sizeof s->scene, "default");
    else if (cu_path_resolve_in(r.paths.assets_dir, s->dir[0] ? s->dir : NULL, scene, "script", !r.paths.contained,
                                s->scene, sizeof s->scene, &pe))
        return cu_doc_fail(&s->doc, cu_doc_get(root, "scene"), err, "\"scene\": %s", pe.msg);
    s->step = 1.0 / 30.0;
    if (!get_num(&r, root, "step", 1e-4, 3600, &s->step, false)) return CU_EXIT_INPUT;
    s->duration = -1;
    if (!get_num(&r, root, "duration", 0, 1e6, &s->duration, false)) return CU_EXIT_INPUT;
    double size[2] = {320, 180};
    if (!get_vec(&r, root, "size", 2, 16384, size, false, NULL)) return CU_EXIT_INPUT;
    if (size[0] < 8 || size[1] < 8 || size[0] != floor(size[0]) || size[1] != floor(size[1]))
        return cu_doc_fail(&s->doc, cu_doc_get(root, "size"), err, "\"size\" is [width, height], integers in [8, 16384]");
    s->width = (int)size[0];
    s->height = (int)size[1];
    if (!get_num(&r, root, "fov", 1, 179, &s->fov, false)) return CU_EXIT_INPUT;
    cu_doc_node *rt = cu_doc_get(root, "realtime");
    if (rt && !want_kind(&r, rt, CU_DOC_BOOL, "realtime")) return CU_EXIT_INPUT;
    s->realtime = rt && rt->boolean;
    cu_doc_node *cam = cu_doc_get(root, "camera");
    s->camera = CU_PLAY_CAMERA_SCENE;
    if (cam && !parse_camera(&r, s, cam)) return CU_EXIT_INPUT;
    cu_doc_node *steps = cu_doc_get(root, "steps");
    if (!steps) return cu_doc_fail(&s->doc, root, err, "missing \"steps\"");
    if (steps->kind != CU_DOC_ARRAY) return cu_doc_fail(&s->doc, steps, err, "\"steps\" must be an array");
    s->steps = calloc((size_t)(steps->count ? steps->count : 1), sizeof *s->steps);
    if (!s->steps) return cu_doc_fail(&s->doc, steps, err, "out of memory");
    double last = 0;
    for (cu_doc_node *o = steps->child; o; o = o->next) {
        cu_play_step *st = &s->steps[s->step_count];
        st->index = s->step_count;
        s->step_count++; /* counted before parsing, so cu_play_script_free sees a partial add */
        if (!parse_step(&r, s, o, st)) return CU_EXIT_INPUT;
        if (s->step_count > 1 && st->t < s->steps[s->step_count - 2].t)
            return cu_doc_fail(&s->doc, o, err, "steps must be in time order (t = %g after %g)", st->t,
                              s->steps[s->step_count - 2].t);
        if (st->t > last) last = st->t;
        if (st->until > last) last = st->until;
    }
    if (!check_unknown(&r, root, "the script")) return CU_EXIT_INPUT;
    /* duration: given, or the last time anything names */
    if (s->camera == CU_PLAY_CAMERA_KEYS && s->keys[s->key_count - 1].t > last) last = s->keys[s->key_count - 1].t;
    if (s->camera == CU_PLAY_CAMERA_ORBIT && s->orbit.t1 > last) last = s->orbit.t1;
    if (s->duration < 0) s->duration = last;
    for (int i = 0; i < s->step_count; i++) {
        cu_play_step *st = &s->steps[i];
        if (st->until < 0) st->until = s->duration;
        if (st->t > s->duration + 1e-9 || st->until > s->duration + 1e-9)
            return cu_doc_fail(&s->doc, NULL, err, "step \"%s\" at %s is past the duration %g s", st->name, st->where,
                              s->duration);
    }
    if (s->camera == CU_PLAY_CAMERA_ORBIT && s->orbit.t1 < 0) s->orbit.t1 = s->duration > s->orbit.t0 ? s->duration : s->orbit.t0 + 1;
    double nf = floor(s->duration / s->step + 1e-9) + 1;
    if (nf > CU_PLAY_MAX_FRAMES)
        return cu_doc_fail(&s->doc, cu_doc_get(root, "step"), err, "%g frames (duration / step + 1) is more than %d", nf,
                          CU_PLAY_MAX_FRAMES);
    s->frames = (int)nf;
    return 0;
}

/* The script as a positioned document (engine/doc's reader), in the words scripts always used:
 * besides what the reader refuses, a NUL byte, a key given twice and a number past the range of
 * a double are errors. */
static cu_status parse_doc(cu_doc *doc, const char *text, size_t len, const char *name, cu_error *err) {
    const char *nm = name ? name : "<memory>";
    const char *nul = memchr(text, 0, len);
    if (nul) {
        memset(doc, 0, sizeof *doc);
        int l, c;
        cu_doc_line_col(text, len, (size_t)(nul - text), &l, &c);
        cu_error_set(err, CU_EXIT_INPUT, "%s:%d:%d: NUL byte in file", nm, l, c);
        return CU_EXIT_INPUT;
    }
    cu_doc_problem pe;
    cu_status st = cu_doc_parse(doc, text, len, nm, CU_PLAY_MAX_DEPTH, &pe);
    if (st) {
        char where[600];
        cu_doc_where_off(doc, pe.kind == CU_DOC_SYNTAX && pe.truncated ? len : pe.off, where, sizeof where);
        switch (pe.kind) {
        case CU_DOC_TOO_DEEP: cu_error_set(err, st, "%s: nesting deeper than %d", where, CU_PLAY_MAX_DEPTH); break;
        case CU_DOC_TRAILING: cu_error_set(err, st, "%s: trailing characters after the JSON value", where); break;
        case CU_DOC_SYNTAX:
            if (pe.truncated)
                cu_error_set(err, st, "%s: unexpected end of file", where);
            else if (pe.wants_key)
                cu_error_set(err, st, "%s: expected a \"key\"", where);
            else
                cu_error_set(err, st, "%s: JSON syntax error near '%.*s'", where,
                             (int)(len - pe.off < 12 ? len - pe.off : 12), doc->text + pe.off);
            break;
        default: cu_error_set(err, CU_EXIT_IO, "%s: out of memory", nm); break;
        }
        return st;
    }
    const cu_doc_node *bad = NULL;
    for (size_t i = 0; i < doc->node_count && !bad; i++)
        if (doc->nodes[i].kind == CU_DOC_NUMBER && !isfinite(doc->nodes[i].num)) bad = &doc->nodes[i];
    const cu_doc_node *dup = cu_doc_first_duplicate_key(doc->root);
    if (dup && (!bad || dup->key_off < bad->off)) {
        char where[600];
        cu_doc_where(doc, dup, true, where, sizeof where);
        cu_error_set(err, CU_EXIT_INPUT, "%s: duplicate key \"%s\"", where, dup->key);
        return CU_EXIT_INPUT;
    }
    if (bad) return cu_doc_fail(doc, bad, err, "number out of range");
    return 0;
}

cu_status cu_play_script_load_memory(cu_play_script *s, const char *text, size_t len, const char *name,
                                     const char *dir, const cu_path_policy *paths, cu_error *err) {
    memset(s, 0, sizeof *s);
    snprintf(s->dir, sizeof s->dir, "%s", dir ? dir : "");
    cu_status st = parse_doc(&s->doc, text, len, name, err);
    if (!st) st = parse(s, paths, err);
    if (st) {
        char keep_path[1024];
        snprintf(keep_path, sizeof keep_path, "%s", s->path);
        cu_play_script_free(s);
        snprintf(s->path, sizeof s->path, "%s", keep_path);
    }
    return st;
}

cu_status cu_play_script_load_file(cu_play_script *s, const char *path, const cu_path_policy *paths, cu_error *err) {
    size_t n = 0;
    cu_error e = {0};
    char *text = cu_read_file(path, &n, 16u << 20, &e);
    if (!text) {
        memset(s, 0, sizeof *s);
        cu_error_set(err, CU_EXIT_INPUT, "%s:1:1: cannot read the script (%s)", path, e.msg);
        return CU_EXIT_INPUT;
    }
    char dir[1024];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash) *slash = 0;
    else snprintf(dir, sizeof dir, ".");
    cu_status st = cu_play_script_load_memory(s, text, n, path, dir, paths, err);
    free(text);
    snprintf(s->path, sizeof s->path, "%s", path);
    return st;
}

void cu_play_script_free(cu_play_script *s) {
    for (int i = 0; i < s->step_count; i++)
        if (s->steps[i].has_add) cu_reflect_free(&cu_type_cloud, &s->steps[i].add);
    free(s->steps);
    free(s->keys);
    cu_doc_free(&s->doc);
    memset(s, 0, sizeof *s);
}

cu_status cu_play_script_load_scene(const cu_play_script *s, cu_scene *scene, cu_error *err) {
    if (!strcmp(s->scene, "default")) return cu_scene_load_default(scene, err);
    return cu_scene_load_file(scene, s->scene, err);
}

int cu_play_find_cloud(const cu_scene *scene, const char *name) {
    for (int i = 0; i < scene->cloud_count; i++)
        if (!strcmp(scene->clouds[i].name, name)) return i;
    return -1;
}

/* ------------------------------------------------------------------------------------------ */
/* Camera path                                                                                 */

/* Cubic Hermite segment with Catmull–Rom tangents for non-uniform key times: C¹, through every
 * key, and a straight line stays a straight line at constant speed. */
static void hermite(const cu_play_key *k, int n, double t, int which, double out[3]) {
    if (n == 1 || t <= k[0].t) {
        memcpy(out, which ? k[0].look : k[0].eye, 3 * sizeof(double));
        return;
    }
    if (t >= k[n - 1].t) {
        memcpy(out, which ? k[n - 1].look : k[n - 1].eye, 3 * sizeof(double));
        return;
    }
    int i = 0;
    while (i + 1 < n - 1 && t >= k[i + 1].t) i++;
#define P(j) (which ? k[j].look : k[j].eye)
    double h = k[i + 1].t - k[i].t, u = (t - k[i].t) / h;
    double h00 = 2 * u * u * u - 3 * u * u + 1, h10 = u * u * u - 2 * u * u + u, h01 = -2 * u * u * u + 3 * u * u,
           h11 = u * u * u - u * u;
    for (int c = 0; c < 3; c++) {
        double m0 = i > 0 ? (P(i + 1)[c] - P(i - 1)[c]) / (k[i + 1].t - k[i - 1].t) : (P(i + 1)[c] - P(i)[c]) / h;
        double m1 = i + 2 < n ? (P(i + 2)[c] - P(i)[c]) / (k[i + 2].t - k[i].t) : (P(i + 1)[c] - P(i)[c]) / h;
        out[c] = h00 * P(i)[c] + h10 * h * m0 + h01 * P(i + 1)[c] + h11 * h * m1;
    }
#undef P
}

void cu_play_camera_at(const cu_play_script *s, const cu_scene *scene, double t, double eye[3], double look[3]) {
    if (s->camera == CU_PLAY_CAMERA_KEYS) {
        hermite(s->keys, s->key_count, t, 0, eye);
        hermite(s->keys, s->key_count, t, 1, look);
        return;
    }
    if (s->camera == CU_PLAY_CAMERA_ORBIT) {
        const cu_play_orbit *o = &s->orbit;
        double c[3] = {o->center[0], o->center[1], o->center[2]};
        int ci = o->cloud[0] && scene ? cu_play_find_cloud(scene, o->cloud) : -1;
        if (ci >= 0) memcpy(c, scene->clouds[ci].position, sizeof c);
        double u = cu_clamp((t - o->t0) / (o->t1 - o->t0), 0, 1);
        double phi = (o->from_deg + (o->to_deg - o->from_deg) * u) * CU_DEG;
        eye[0] = c[0] + o->radius * cos(phi);
        eye[1] = o->height;
        eye[2] = c[2] + o->radius * sin(phi);
        if (o->has_look) memcpy(look, o->look, 3 * sizeof(double));
        else memcpy(look, c, 3 * sizeof(double));
        return;
    }
    if (scene) {
        memcpy(eye, scene->camera.eye, 3 * sizeof(double));
        memcpy(look, scene->camera.look, 3 * sizeof(double));
    } else {
        eye[0] = -3000, eye[1] = 50, eye[2] = 0;
        look[0] = 0, look[1] = 1500, look[2] = 0;
    }
}

/* ------------------------------------------------------------------------------------------ */
/* Scene edits                                                                                 */

static cu_status need_cloud(const cu_scene *sc, const cu_play_step *st, int *idx, cu_error *err) {
    *idx = cu_play_find_cloud(sc, st->cloud);
    if (*idx >= 0) return 0;
    cu_error_set(err, CU_EXIT_INPUT, "%s: step \"%s\" (%s): the scene has no cloud \"%s\"", st->where, st->name,
                 cu_play_step_kind_name(st->kind), st->cloud);
    return CU_EXIT_INPUT;
}

cu_status cu_play_apply_action(cu_scene *sc, const cu_play_script *s, const cu_play_step *st, cu_error *err) {
    int ci = -1;
    cu_status rc = 0;
    switch (st->kind) {
    case CU_PLAY_SUN:
        if (st->has_direction) memcpy(sc->sun.direction, st->direction, sizeof st->direction);
        if (st->has_direction) sc->sun.has_time = false; /* a direction of its own (docs/scene.md sun.time) */
        if (st->has_irradiance) memcpy(sc->sun.irradiance, st->irradiance, sizeof st->irradiance);
        return 0;
    case CU_PLAY_MOVE_CLOUD:
        if ((rc = need_cloud(sc, st, &ci, err))) return rc;
        for (int k = 0; k < 3; k++) sc->clouds[ci].position[k] = st->relative ? sc->clouds[ci].position[k] + st->vec[k] : st->vec[k];
        return 0;
    case CU_PLAY_ADD_CLOUD: {
        if (cu_play_find_cloud(sc, st->cloud) >= 0) {
            cu_error_set(err, CU_EXIT_INPUT, "%s: step \"%s\" (add_cloud): the scene already has a cloud \"%s\"", st->where,
                         st->name, st->cloud);
            return CU_EXIT_INPUT;
        }
        const cu_field *f = cu_reflect_field(&cu_type_scene, "clouds");
        int n = sc->cloud_count;
        if (!f || !cu_reflect_array_resize(f, sc, n + 1)) {
            cu_error_set(err, CU_EXIT_IO, "%s: step \"%s\": out of memory", st->where, st->name);
            return CU_EXIT_IO;
        }
        cu_reflect_free(&cu_type_cloud, &sc->clouds[n]);
        if (!cu_reflect_copy(&cu_type_cloud, &sc->clouds[n], &st->add)) {
            cu_reflect_array_resize(f, sc, n);
            cu_error_set(err, CU_EXIT_IO, "%s: step \"%s\": out of memory", st->where, st->name);
            return CU_EXIT_IO;
        }
        if (!sc->clouds[n].has_bake) sc->clouds[n].bake = sc->bake;
        return 0;
    }
    case CU_PLAY_REMOVE_CLOUD: {
        if ((rc = need_cloud(sc, st, &ci, err))) return rc;
        cu_cloud_desc gone = sc->clouds[ci];
        memmove(&sc->clouds[ci], &sc->clouds[ci + 1], (size_t)(sc->cloud_count - ci - 1) * sizeof *sc->clouds);
        sc->cloud_count--;
        cu_reflect_free(&cu_type_cloud, &gone);
        return 0;
    }
    case CU_PLAY_EDIT_CLOUD: {
        if ((rc = need_cloud(sc, st, &ci, err))) return rc;
        cu_cloud_desc *c = &sc->clouds[ci];
        if (st->set.obj && (rc = cu_play_apply_set(&s->doc, st->set.obj, &cu_type_cloud, c, err))) return rc;
        if (st->ellipsoid_set.obj) {
            if (st->ellipsoid >= c->ellipsoid_count) {
                cu_error_set(err, CU_EXIT_INPUT, "%s: step \"%s\" (edit_cloud): cloud \"%s\" has %d ellipsoids, no index %d",
                             st->where, st->name, st->cloud, c->ellipsoid_count, st->ellipsoid);
                return CU_EXIT_INPUT;
            }
            rc = cu_play_apply_set(&s->doc, st->ellipsoid_set.obj, &cu_type_ellipsoid, &c->ellipsoids[st->ellipsoid], err);
        }
        return rc;
    }
    case CU_PLAY_BAKE_SETTING:
        if (st->cloud[0]) {
            if ((rc = need_cloud(sc, st, &ci, err))) return rc;
            cu_cloud_desc *c = &sc->clouds[ci];
            if (!c->has_bake) {
                c->bake = sc->bake;
                c->has_bake = true;
            }
            return cu_play_apply_set(&s->doc, st->set.obj, &cu_type_bake, &c->bake, err);
        } else {
            if ((rc = cu_play_apply_set(&s->doc, st->set.obj, &cu_type_bake, &sc->bake, err))) return rc;
            for (int i = 0; i < sc->cloud_count; i++) /* clouds that inherit follow (cu_scene_cloud_bake) */
                if (!sc->clouds[i].has_bake) sc->clouds[i].bake = sc->bake;
            return 0;
        }
    default:
        return 0;
    }
}
