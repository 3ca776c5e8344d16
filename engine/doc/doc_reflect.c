/* doc_reflect.c — structs described by reflection tables, to and from positioned documents.
 *
 * Loading is driven by the tables (ecs/reflect.h): every key is looked up, type- and range-checked
 * and stored by one generic walker, so a field added to a table is loaded, validated and saved
 * without touching this file. Messages read "FILE:LINE:COL: what (key.path)".
 *
 * Saving writes keys in table order with numbers in their shortest round-tripping form, so
 * load → save is a fixed point (load → save → load → save is byte-identical). A sub-struct with a
 * base (cu_doc_hooks.field_base) is saved as the keys that differ from it.
 */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "doc/doc.h"

/* ------------------------------------------------------------------------------------------ */
/* Messages                                                                                    */

typedef struct cu_doc_loader {
    const cu_doc *doc;
    const cu_doc_hooks *hooks;
    cu_error *err;
    bool failed;
    int warnings;
    char path[512]; /* key path of the value being loaded, "clouds[2].radii" */
    size_t path_len;
} loader;

static void fmt_pos(const loader *L, size_t off, char *buf, size_t cap) { cu_doc_where_off(L->doc, off, buf, cap); }

static size_t node_off(const cu_doc_node *node, bool at_key) {
    if (!node) return 0;
    return at_key ? node->key_off : node->off;
}

static const char *path_or_root(const loader *L) { return L->path_len ? L->path : "top level"; }

static void fail_va(loader *L, const cu_doc_node *node, bool at_key, const char *fmt, va_list ap) {
    if (L->failed) return;
    L->failed = true;
    char where[400], what[300];
    fmt_pos(L, node_off(node, at_key), where, sizeof where);
    vsnprintf(what, sizeof what, fmt, ap);
    cu_error_set(L->err, CU_EXIT_INPUT, "%s: %s (%s)", where, what, path_or_root(L));
}

__attribute__((format(printf, 4, 5))) static void fail_at(loader *L, const cu_doc_node *node, bool at_key,
                                                          const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fail_va(L, node, at_key, fmt, ap);
    va_end(ap);
}

#define MAX_KEY_WARNINGS 20

static void warn_unknown(loader *L, const cu_doc_node *node) {
    L->warnings++;
    const char *tag = L->hooks && L->hooks->warn_tag ? L->hooks->warn_tag : "DOC";
    if (L->warnings > MAX_KEY_WARNINGS) {
        if (L->warnings == MAX_KEY_WARNINGS + 1)
            CU_WARN(tag, "%s: more unknown keys; further ones are not reported", L->doc->name);
        return;
    }
    char where[400];
    fmt_pos(L, node_off(node, true), where, sizeof where);
    CU_WARN(tag, "%s: unknown key '%s' ignored (%s%s%s)", where, node->key, L->path, L->path_len ? "." : "",
            node->key);
}

static size_t path_push_key(loader *L, const char *key) {
    size_t old = L->path_len;
    int n = snprintf(L->path + old, sizeof L->path - old, "%s%s", old ? "." : "", key);
    if (n > 0) L->path_len = old + (size_t)n < sizeof L->path ? old + (size_t)n : sizeof L->path - 1;
    return old;
}

static size_t path_push_index(loader *L, int i) {
    size_t old = L->path_len;
    int n = snprintf(L->path + old, sizeof L->path - old, "[%d]", i);
    if (n > 0) L->path_len = old + (size_t)n < sizeof L->path ? old + (size_t)n : sizeof L->path - 1;
    return old;
}

static void path_pop(loader *L, size_t old) {
    L->path_len = old;
    L->path[old] = 0;
}

/* ------------------------------------------------------------------------------------------ */
/* Generic load                                                                                */

static bool is_kind(const cu_doc_node *n, cu_doc_kind k) { return n && n->kind == k; }

static void load_struct(loader *L, const cu_type *t, void *obj, const cu_doc_node *node);

/* One number into scalar i of field f. */
static void load_number(loader *L, const cu_field *f, void *obj, int i, const cu_doc_node *n) {
    char *p = (char *)obj + f->offset;
    if (f->type == CU_F_BOOL) {
        if (!is_kind(n, CU_DOC_BOOL)) {
            fail_at(L, n, false, "expected true or false, found %s", cu_doc_kind_name(n->kind));
            return;
        }
        ((bool *)p)[i] = n->boolean;
        return;
    }
    if (!is_kind(n, CU_DOC_NUMBER)) {
        fail_at(L, n, false, "expected a number, found %s", cu_doc_kind_name(n->kind));
        return;
    }
    double v = n->num;
    if (!isfinite(v)) {
        fail_at(L, n, false, "number is not finite (NaN and infinities are not allowed)");
        return;
    }
    bool integral = f->type == CU_F_I32 || f->type == CU_F_U32 || f->type == CU_F_U64;
    if (integral && v != floor(v)) {
        fail_at(L, n, false, "expected an integer, found %.17g", v);
        return;
    }
    if (f->min <= f->max && !(v >= f->min && v <= f->max)) {
        char a[40], lo[40], hi[40];
        cu_doc_format_double(a, sizeof a, v);
        cu_doc_format_double(lo, sizeof lo, f->min);
        cu_doc_format_double(hi, sizeof hi, f->max);
        fail_at(L, n, false, "value %s is out of range [%s, %s]%s%s", a, lo, hi, f->units && *f->units ? " " : "",
                f->units ? f->units : "");
        return;
    }
    switch (f->type) {
    case CU_F_I32:
        if (v < INT32_MIN || v > INT32_MAX) break;
        ((int32_t *)p)[i] = (int32_t)v;
        return;
    case CU_F_U32:
        if (v < 0 || v > UINT32_MAX) break;
        ((uint32_t *)p)[i] = (uint32_t)v;
        return;
    case CU_F_U64:
        if (v < 0 || v >= 18446744073709551616.0) break;
        ((uint64_t *)p)[i] = (uint64_t)v;
        return;
    case CU_F_F32:
        if (fabs(v) > FLT_MAX) break;
        ((float *)p)[i] = (float)v;
        return;
    case CU_F_F64:
        ((double *)p)[i] = v;
        return;
    default:
        return;
    }
    fail_at(L, n, false, "value %.17g does not fit the field's type", v);
}

static void load_field(loader *L, const cu_field *f, void *obj, const cu_doc_node *n) {
    char *p = (char *)obj + f->offset;
    switch (f->type) {
    case CU_F_STR: {
        if (!is_kind(n, CU_DOC_STRING)) {
            fail_at(L, n, false, "expected a string, found %s", cu_doc_kind_name(n->kind));
            return;
        }
        size_t l = strlen(n->str);
        if (f->count <= 0 || l >= (size_t)f->count) {
            fail_at(L, n, false, "string is %zu bytes, longer than the limit of %d", l, f->count > 0 ? f->count - 1 : 0);
            return;
        }
        memcpy(p, n->str, l + 1);
        return;
    }
    case CU_F_ENUM: {
        int v = is_kind(n, CU_DOC_STRING) ? cu_reflect_enum_value(f->enums, n->str) : -1;
        if (v < 0) {
            char names[256] = "";
            size_t o = 0;
            for (const cu_enum_item *e = f->enums; e && e->name && o < sizeof names; e++) {
                int w = snprintf(names + o, sizeof names - o, "%s\"%s\"", o ? ", " : "", e->name);
                if (w > 0) o += (size_t)w;
            }
            if (is_kind(n, CU_DOC_STRING))
                fail_at(L, n, false, "\"%s\" is not one of %s", n->str, names);
            else
                fail_at(L, n, false, "expected one of %s, found %s", names, cu_doc_kind_name(n->kind));
            return;
        }
        *(int *)p = v;
        return;
    }
    case CU_F_STRUCT:
        load_struct(L, f->sub, p, n);
        return;
    case CU_F_ARRAY: {
        if (!is_kind(n, CU_DOC_ARRAY)) {
            fail_at(L, n, false, "expected an array, found %s", cu_doc_kind_name(n->kind));
            return;
        }
        int count = 0;
        for (const cu_doc_node *e = n->child; e; e = e->next) {
            if (f->max_count > 0 && count >= f->max_count) {
                fail_at(L, e, false, "more than %d elements (the limit)", f->max_count);
                return;
            }
            count++;
        }
        char *data = count ? calloc((size_t)count, f->sub->size) : NULL;
        if (count && !data) {
            fail_at(L, n, false, "out of memory for %d elements", count);
            return;
        }
        memcpy(p, &data, sizeof data);
        int filled = 0;
        int i = 0;
        for (const cu_doc_node *e = n->child; e && !L->failed; e = e->next, i++) {
            void *el = data + (size_t)i * f->sub->size;
            if (L->hooks && L->hooks->element_defaults) L->hooks->element_defaults(L->hooks->user, f->sub, el);
            else cu_reflect_defaults(f->sub, el);
            filled = i + 1;
            memcpy((char *)obj + f->count_offset, &filled, sizeof filled);
            size_t old = path_push_index(L, i);
            load_struct(L, f->sub, el, e);
            path_pop(L, old);
        }
        return;
    }
    default:
        break;
    }
    /* Numeric: a scalar, or an array of exactly `count` numbers. */
    if (f->count <= 1) {
        load_number(L, f, obj, 0, n);
        return;
    }
    int sz = is_kind(n, CU_DOC_ARRAY) ? n->count : -1;
    if (sz != f->count) {
        if (sz < 0)
            fail_at(L, n, false, "expected an array of %d numbers, found %s", f->count, cu_doc_kind_name(n->kind));
        else
            fail_at(L, n, false, "expected an array of %d numbers, found %d elements", f->count, sz);
        return;
    }
    int i = 0;
    for (const cu_doc_node *e = n->child; e && !L->failed; e = e->next, i++) {
        size_t old = path_push_index(L, i);
        load_number(L, f, obj, i, e);
        path_pop(L, old);
    }
}

/* A key given twice is refused: the parser keeps both and a reader would silently use the first.
 * The later occurrence (in the file) is named. */
static void check_duplicate_keys(loader *L, const cu_doc_node *node) {
    const cu_doc_node *dup = cu_doc_duplicate_key(node);
    if (!dup) return;
    size_t old = path_push_key(L, dup->key);
    fail_at(L, dup, true, "duplicate key '%s'", dup->key);
    path_pop(L, old);
}

static void load_struct(loader *L, const cu_type *t, void *obj, const cu_doc_node *node) {
    if (L->failed) return;
    if (!is_kind(node, CU_DOC_OBJECT)) {
        fail_at(L, node, false, "expected an object, found %s", node ? cu_doc_kind_name(node->kind) : "nothing");
        return;
    }
    check_duplicate_keys(L, node);
    if (L->failed) return;
    for (const cu_doc_node *c = node->child; c; c = c->next)
        if (!cu_reflect_field(t, c->key)) warn_unknown(L, c);
    for (int k = 0; k < t->field_count && !L->failed; k++) {
        const cu_field *f = &t->fields[k];
        const cu_doc_node *c = cu_doc_find(node, f->name);
        if (!c) {
            if (f->flags & CU_FIELD_REQUIRED) fail_at(L, node, false, "missing required key '%s'", f->name);
            continue;
        }
        if ((f->flags & CU_FIELD_PRESENCE) && f->present_offset) {
            bool yes = true;
            memcpy((char *)obj + f->present_offset, &yes, sizeof yes);
        }
        size_t old = path_push_key(L, f->name);
        if (L->hooks && L->hooks->before_field) L->hooks->before_field(L->hooks->user, t, obj, f);
        load_field(L, f, obj, c);
        path_pop(L, old);
    }
    if (!L->failed && L->hooks && L->hooks->validate) {
        cu_doc_check ctx = {L, node};
        L->hooks->validate(L->hooks->user, &ctx, t, obj);
    }
}

cu_status cu_doc_load(const cu_doc *doc, const cu_doc_node *node, const char *key_path, const cu_type *t, void *obj,
                      const cu_doc_hooks *hooks, cu_error *err) {
    loader L = {.doc = doc, .hooks = hooks, .err = err};
    if (key_path && *key_path) snprintf(L.path, sizeof L.path, "%s", key_path);
    L.path_len = strlen(L.path);
    load_struct(&L, t, obj, node);
    if (!L.failed) return 0;
    return err && err->status ? err->status : CU_EXIT_INPUT;
}

const cu_doc_node *cu_doc_check_child(const cu_doc_check *c, const char *key) { return cu_doc_find(c->node, key); }

void cu_doc_check_fail(const cu_doc_check *c, const cu_doc_node *node, const char *key, const char *fmt, ...) {
    loader *L = c->loader;
    if (L->failed) return;
    char what[300];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    size_t old = key ? path_push_key(L, key) : L->path_len;
    fail_at(L, node ? node : c->node, false, "%s", what);
    path_pop(L, old);
}

cu_status cu_doc_fail_path(const cu_doc *doc, const cu_doc_node *node, const char *key_path, cu_error *err,
                           const char *fmt, ...) {
    loader L = {.doc = doc, .err = err};
    if (key_path && *key_path) snprintf(L.path, sizeof L.path, "%s", key_path);
    L.path_len = strlen(L.path);
    va_list ap;
    va_start(ap, fmt);
    fail_va(&L, node, false, fmt, ap);
    va_end(ap);
    return CU_EXIT_INPUT;
}

/* ------------------------------------------------------------------------------------------ */
/* Canonical save                                                                              */

typedef struct emitter {
    char *buf;
    size_t len, cap;
    bool oom;
    const cu_doc_hooks *hooks;
} emitter;

static void put(emitter *e, const char *s, size_t n) {
    if (e->oom) return;
    if (!cu_grow((void **)&e->buf, &e->cap, e->len + n + 1, 1, 4096, 0)) {
        e->oom = true;
        return;
    }
    memcpy(e->buf + e->len, s, n);
    e->len += n;
    e->buf[e->len] = 0;
}

static void puts_(emitter *e, const char *s) { put(e, s, strlen(s)); }

static void indent(emitter *e, int level) {
    for (int i = 0; i < level; i++) put(e, "  ", 2);
}

static void put_string(emitter *e, const char *s) {
    put(e, "\"", 1);
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        char tmp[8];
        if (*p == '"' || *p == '\\') {
            tmp[0] = '\\';
            tmp[1] = (char)*p;
            put(e, tmp, 2);
        } else if (*p < 0x20) {
            snprintf(tmp, sizeof tmp, "\\u%04x", *p);
            puts_(e, tmp);
        } else {
            put(e, (const char *)p, 1);
        }
    }
    put(e, "\"", 1);
}

static void put_scalar(emitter *e, const cu_field *f, const void *obj, int i) {
    const char *p = (const char *)obj + f->offset;
    char tmp[64];
    switch (f->type) {
    case CU_F_BOOL: puts_(e, ((const bool *)p)[i] ? "true" : "false"); return;
    case CU_F_I32: snprintf(tmp, sizeof tmp, "%d", (int)((const int32_t *)p)[i]); break;
    case CU_F_U32: snprintf(tmp, sizeof tmp, "%u", (unsigned)((const uint32_t *)p)[i]); break;
    case CU_F_U64: snprintf(tmp, sizeof tmp, "%llu", (unsigned long long)((const uint64_t *)p)[i]); break;
    case CU_F_F32: cu_doc_format_float(tmp, sizeof tmp, ((const float *)p)[i]); break;
    case CU_F_F64: cu_doc_format_double(tmp, sizeof tmp, ((const double *)p)[i]); break;
    default: tmp[0] = 0; break;
    }
    puts_(e, tmp);
}

/* Leaf types (no nested objects or arrays of objects, but for CU_FIELD_INLINE objects) are written on one line. */
static bool type_is_leaf(const cu_type *t) {
    for (int k = 0; k < t->field_count; k++)
        if ((t->fields[k].type == CU_F_STRUCT && !(t->fields[k].flags & CU_FIELD_INLINE)) ||
            t->fields[k].type == CU_F_ARRAY)
            return false;
    return true;
}

static bool field_equal(const cu_field *f, const void *a, const void *b) {
    const char *pa = (const char *)a + f->offset, *pb = (const char *)b + f->offset;
    switch (f->type) {
    case CU_F_STR: return strncmp(pa, pb, (size_t)f->count) == 0;
    case CU_F_STRUCT: return cu_reflect_equal(f->sub, pa, pb);
    case CU_F_ARRAY: return false; /* arrays are always written in full */
    default: {
        int n = f->count > 0 ? f->count : 1;
        for (int i = 0; i < n; i++) {
            double x, y;
            cu_reflect_get_number(f, a, i, &x);
            cu_reflect_get_number(f, b, i, &y);
            if (x != y) return false;
        }
        return true;
    }
    }
}

static void emit_struct(emitter *e, const cu_type *t, const void *obj, const void *base, int level);

/* Writes the value of f (no key). */
static void emit_value(emitter *e, const cu_type *t, const cu_field *f, const void *obj, const void *base, int level) {
    const char *p = (const char *)obj + f->offset;
    switch (f->type) {
    case CU_F_STR: put_string(e, p); return;
    case CU_F_ENUM: {
        const char *nm = cu_reflect_enum_name(f->enums, *(const int *)p);
        put_string(e, nm ? nm : "");
        return;
    }
    case CU_F_STRUCT: {
        const void *fb = base ? (const char *)base + f->offset
                         : e->hooks && e->hooks->field_base ? e->hooks->field_base(e->hooks->user, t, obj, f)
                                                            : NULL;
        emit_struct(e, f->sub, p, fb, level);
        return;
    }
    case CU_F_ARRAY: {
        const char *data;
        int n;
        memcpy(&data, p, sizeof data);
        memcpy(&n, (const char *)obj + f->count_offset, sizeof n);
        if (n <= 0 || !data) {
            puts_(e, "[]");
            return;
        }
        bool leaf = type_is_leaf(f->sub);
        puts_(e, "[\n");
        for (int i = 0; i < n; i++) {
            indent(e, level + 1);
            emit_struct(e, f->sub, data + (size_t)i * f->sub->size, NULL, leaf ? -1 : level + 1);
            puts_(e, i + 1 < n ? ",\n" : "\n");
        }
        indent(e, level);
        puts_(e, "]");
        return;
    }
    default:
        break;
    }
    if (f->count <= 1) {
        put_scalar(e, f, obj, 0);
        return;
    }
    puts_(e, "[");
    for (int i = 0; i < f->count; i++) {
        if (i) puts_(e, ", ");
        put_scalar(e, f, obj, i);
    }
    puts_(e, "]");
}

/* Every element of a numeric or enum field equals the field's default. */
static bool at_default(const cu_field *f, const void *obj) {
    const char *p = (const char *)obj + f->offset;
    if (f->type == CU_F_ARRAY) { /* an array's default is empty */
        int n;
        memcpy(&n, (const char *)obj + f->count_offset, sizeof n);
        return n == 0;
    }
    for (int i = 0; i < f->count; i++) {
        double v;
        if (f->type == CU_F_I32 || f->type == CU_F_ENUM) {
            int x;
            memcpy(&x, p + (size_t)i * sizeof x, sizeof x);
            v = x;
        } else if (f->type == CU_F_F64) {
            memcpy(&v, p + (size_t)i * sizeof v, sizeof v);
        } else {
            return false;
        }
        if (v != f->def) return false;
    }
    return true;
}

static bool field_saved(const cu_field *f, const void *obj, const void *base) {
    if (f->flags & CU_FIELD_NOSAVE) return false;
    if ((f->flags & CU_FIELD_PRESENCE) && f->present_offset) {
        bool present;
        memcpy(&present, (const char *)obj + f->present_offset, sizeof present);
        if (!present) return false;
    }
    if (base && f->type != CU_F_ARRAY && field_equal(f, obj, base)) return false;
    if ((f->flags & CU_FIELD_SKIP_DEFAULT) && at_default(f, obj)) return false;
    return true;
}

/* level < 0: write on one line. base: when not NULL, only keys whose values differ from it. */
static void emit_struct(emitter *e, const cu_type *t, const void *obj, const void *base, int level) {
    bool one_line = level < 0 || type_is_leaf(t);
    int n = 0;
    for (int k = 0; k < t->field_count; k++)
        if (field_saved(&t->fields[k], obj, base)) n++;
    if (n == 0) {
        puts_(e, "{}");
        return;
    }
    puts_(e, one_line ? "{" : "{\n");
    int w = 0;
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (!field_saved(f, obj, base)) continue;
        if (!one_line) indent(e, level + 1);
        put_string(e, f->name);
        puts_(e, ": ");
        emit_value(e, t, f, obj, base, one_line ? -1 : level + 1);
        w++;
        if (one_line) {
            if (w < n) puts_(e, ", ");
        } else {
            puts_(e, w < n ? ",\n" : "\n");
        }
    }
    if (!one_line) indent(e, level);
    puts_(e, "}");
}

char *cu_doc_to_json(const cu_type *t, const void *obj, const cu_doc_hooks *hooks) {
    emitter e = {.hooks = hooks};
    emit_struct(&e, t, obj, NULL, 0);
    puts_(&e, "\n");
    if (e.oom) {
        free(e.buf);
        return NULL;
    }
    return e.buf;
}

/* ------------------------------------------------------------------------------------------ */
/* Schema                                                                                      */

static void fmt_num(char *b, size_t cap, const cu_field *f, double v) {
    if (f->type == CU_F_F64 || f->type == CU_F_F32) snprintf(b, cap, "%.10g", v);
    else snprintf(b, cap, "%.0f", v);
}

static void type_text(const cu_field *f, char *b, size_t cap) {
    const char *base = "?";
    switch (f->type) {
    case CU_F_BOOL: base = "boolean"; break;
    case CU_F_I32:
    case CU_F_U32:
    case CU_F_U64: base = "integer"; break;
    case CU_F_F32:
    case CU_F_F64: base = "number"; break;
    case CU_F_STR: snprintf(b, cap, "string"); return;
    case CU_F_ENUM: {
        size_t o = (size_t)snprintf(b, cap, "one of ");
        for (const cu_enum_item *e = f->enums; e && e->name && o < cap; e++)
            o += (size_t)snprintf(b + o, cap - o, "%s`\"%s\"`", e == f->enums ? "" : ", ", e->name);
        return;
    }
    case CU_F_STRUCT: snprintf(b, cap, "object (%s)", f->sub->name); return;
    case CU_F_ARRAY: snprintf(b, cap, "array of %s", f->sub->name); return;
    }
    if (f->count > 1) snprintf(b, cap, "[%s × %d]", base, f->count);
    else snprintf(b, cap, "%s", base);
}

static void default_text(const cu_field *f, char *b, size_t cap) {
    char n[40];
    if (f->flags & CU_FIELD_REQUIRED) {
        snprintf(b, cap, "**required**");
        return;
    }
    switch (f->type) {
    case CU_F_STRUCT:
        snprintf(b, cap, (f->flags & CU_FIELD_PRESENCE) ? "absent" : "all defaults");
        return;
    case CU_F_ARRAY: snprintf(b, cap, "`[]`"); return;
    case CU_F_STR: snprintf(b, cap, "`\"\"`"); return;
    case CU_F_ENUM: snprintf(b, cap, "`\"%s\"`", cu_reflect_enum_name(f->enums, (int)f->def)); return;
    case CU_F_BOOL: snprintf(b, cap, f->def != 0 ? "`true`" : "`false`"); return;
    default: break;
    }
    fmt_num(n, sizeof n, f, f->def);
    if (f->count == 2) snprintf(b, cap, "`[%s, %s]`", n, n);
    else if (f->count > 1) snprintf(b, cap, "`[%s, %s, %s%s]`", n, n, n, f->count > 3 ? ", ..." : "");
    else snprintf(b, cap, "`%s`", n);
}

static void range_text(const cu_field *f, char *b, size_t cap) {
    b[0] = 0;
    if (f->type == CU_F_ARRAY) {
        if (f->max_count > 0) snprintf(b, cap, "at most %d elements", f->max_count);
        return;
    }
    if (f->type == CU_F_STR) {
        snprintf(b, cap, "at most %d bytes", f->count - 1);
        return;
    }
    if (f->min > f->max || f->type == CU_F_ENUM || f->type == CU_F_STRUCT) return;
    char lo[40], hi[40];
    fmt_num(lo, sizeof lo, f, f->min);
    fmt_num(hi, sizeof hi, f, f->max);
    snprintf(b, cap, "%s … %s", lo, hi);
}

#define MAX_SCHEMA_TYPES 32

static void print_type(FILE *out, const cu_type *t, const char *path, const char *top, const cu_type **seen,
                       int *nseen) {
    for (int i = 0; i < *nseen; i++)
        if (seen[i] == t) return;
    if (*nseen >= MAX_SCHEMA_TYPES) return;
    seen[(*nseen)++] = t;
    fprintf(out, "### `%s` (%s)\n\n", path, t->name);
    fprintf(out, "| key | type | default | range | units | meaning |\n|---|---|---|---|---|---|\n");
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->flags & CU_FIELD_NOSAVE) continue;
        char ty[256], def[160], rg[160];
        type_text(f, ty, sizeof ty);
        default_text(f, def, sizeof def);
        range_text(f, rg, sizeof rg);
        fprintf(out, "| `%s` | %s | %s | %s | %s | %s%s |\n", f->name, ty, def, rg, f->units ? f->units : "",
                f->doc ? f->doc : "", (f->flags & CU_FIELD_UNIT) ? " (normalised to unit length)" : "");
    }
    fprintf(out, "\n");
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->type != CU_F_STRUCT && f->type != CU_F_ARRAY) continue;
        char sub[256];
        if (!path[0] || !strcmp(path, top))
            snprintf(sub, sizeof sub, "%s%s", f->name, f->type == CU_F_ARRAY ? "[]" : "");
        else
            snprintf(sub, sizeof sub, "%s.%s%s", path, f->name, f->type == CU_F_ARRAY ? "[]" : "");
        print_type(out, f->sub, sub, top, seen, nseen);
    }
}

void cu_doc_print_schema(FILE *out, const cu_type *t, const char *top_label) {
    const cu_type *seen[MAX_SCHEMA_TYPES];
    int nseen = 0;
    print_type(out, t, top_label, top_label, seen, &nseen);
}
