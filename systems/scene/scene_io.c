/* scene_io.c — scene files: JSON load with positions, validation, canonical save (SPEC §7).
 *
 * The only file of the engine that includes cJSON. Loading is driven by the reflection tables of
 * scene_types.c: every key is looked up, type- and range-checked and stored by one generic walker,
 * so a field added to a table is loaded, validated and saved without touching this file.
 *
 * cJSON gives no positions, so errors would have no line and column. Two passes over the text
 * fix that: before cJSON runs, a bracket counter refuses nesting deeper than CU_MAX_JSON_DEPTH
 * (cJSON recurses, and its own limit is 1000); after cJSON accepted the text, a scanner records
 * the offset of every value (and of its key) in document order. Walking the cJSON tree in the
 * same pre-order pairs each node with its offset. Messages read "FILE:LINE:COL: what (key.path)",
 * with LINE and COL counted from 1 and COL in bytes.
 *
 * Saving writes keys in table order with numbers in their shortest round-tripping form, so
 * load → save is a fixed point (load → save → load → save is byte-identical). A cloud's "bake"
 * and "phase" overrides are saved as the keys that differ from what they inherit, so editing the
 * scene's bake settings still reaches every cloud that did not override them.
 */
#include <cJSON.h>
#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "core/log.h"
#include "core/util.h"
#include "scene/scene.h"
#include "scene/scene_internal.h"

/* ------------------------------------------------------------------------------------------ */
/* Positions                                                                                   */

typedef struct pos_entry {
    const cJSON *node;
    size_t value_off; /* first byte of the value */
    size_t key_off;   /* opening quote of its key; SIZE_MAX for array elements and the root */
} pos_entry;

typedef struct loader {
    const char *name; /* file name used in messages */
    const char *text;
    size_t len;
    pos_entry *pos;   /* sorted by node pointer after scanning */
    size_t npos;
    size_t scan_count;
    cu_error *err;
    bool failed;
    int warnings;
    cu_scene *scene;
    char path[512];   /* key path of the value being loaded, "clouds[2].radii" */
    size_t path_len;
} loader;

void cu_scene_line_col(const char *text, size_t len, size_t off, int *line, int *col) {
    int l = 1, c = 1;
    if (off > len) off = len;
    for (size_t i = 0; i < off; i++) {
        if (text[i] == '\n') {
            l++;
            c = 1;
        } else {
            c++;
        }
    }
    *line = l;
    *col = c;
}

/* Depth check before cJSON sees the text. Returns the offset of the first bracket past the limit
 * or SIZE_MAX. Strings are skipped so brackets inside them do not count. */
size_t cu_scene_depth_check(const char *t, size_t len, int max_depth) {
    int depth = 0;
    bool in_str = false;
    for (size_t i = 0; i < len; i++) {
        char c = t[i];
        if (in_str) {
            if (c == '\\') i++;
            else if (c == '"') in_str = false;
            continue;
        }
        if (c == '"') in_str = true;
        else if (c == '[' || c == '{') {
            if (++depth > max_depth) return i;
        } else if (c == ']' || c == '}') {
            depth--;
        }
    }
    return SIZE_MAX;
}

static size_t skip_ws(const char *t, size_t len, size_t i) {
    while (i < len && (unsigned char)t[i] <= 32) i++;
    return i;
}

static size_t skip_string(const char *t, size_t len, size_t i) {
    if (i >= len || t[i] != '"') return i;
    for (i++; i < len; i++) {
        if (t[i] == '\\') i++;
        else if (t[i] == '"') return i + 1;
    }
    return len;
}

typedef struct scan {
    const char *t;
    size_t len;
    size_t *vals, *keys;
    size_t n, cap;
    bool oom;
} scan;

static void scan_record(scan *s, size_t v, size_t k) {
    if (s->n == s->cap) {
        size_t nc = s->cap ? s->cap * 2 : 256;
        size_t *nv = realloc(s->vals, nc * sizeof *nv);
        if (nv) s->vals = nv;
        size_t *nk = realloc(s->keys, nc * sizeof *nk);
        if (nk) s->keys = nk;
        if (!nv || !nk) {
            s->oom = true;
            return;
        }
        s->cap = nc;
    }
    s->vals[s->n] = v;
    s->keys[s->n] = k;
    s->n++;
}

/* Records the value starting at i (text cJSON accepted, so the grammar holds; bounds are still
 * checked everywhere). Recursion depth is bounded by the depth check. Returns the offset after it. */
static size_t scan_value(scan *s, size_t i, size_t key) {
    const char *t = s->t;
    size_t len = s->len;
    i = skip_ws(t, len, i);
    if (i >= len || s->oom) return len;
    scan_record(s, i, key);
    char c = t[i];
    if (c == '{' || c == '[') {
        char close = c == '{' ? '}' : ']';
        i = skip_ws(t, len, i + 1);
        if (i < len && t[i] == close) return i + 1;
        while (i < len) {
            size_t k = SIZE_MAX;
            if (c == '{') {
                i = skip_ws(t, len, i);
                k = i;
                i = skip_ws(t, len, skip_string(t, len, i));
                if (i < len && t[i] == ':') i++;
            }
            i = skip_ws(t, len, scan_value(s, i, k));
            if (i < len && t[i] == ',') {
                i++;
                continue;
            }
            if (i < len && t[i] == close) return i + 1;
            return len;
        }
        return len;
    }
    if (c == '"') return skip_string(t, len, i);
    while (i < len && (unsigned char)t[i] > 32 && t[i] != ',' && t[i] != ']' && t[i] != '}') i++;
    return i;
}

static int cmp_pos(const void *a, const void *b) {
    uintptr_t x = (uintptr_t)((const pos_entry *)a)->node, y = (uintptr_t)((const pos_entry *)b)->node;
    return x < y ? -1 : x > y;
}

static size_t count_nodes(const cJSON *n) {
    size_t c = 1;
    for (const cJSON *ch = n->child; ch; ch = ch->next) c += count_nodes(ch);
    return c;
}

static void assign_nodes(loader *L, const cJSON *n, const scan *s, size_t *k) {
    size_t i = (*k)++;
    L->pos[i].node = n;
    L->pos[i].value_off = i < s->n ? s->vals[i] : 0;
    L->pos[i].key_off = i < s->n ? s->keys[i] : SIZE_MAX;
    for (const cJSON *ch = n->child; ch; ch = ch->next) assign_nodes(L, ch, s, k);
}

static bool build_positions(loader *L, const cJSON *root, size_t start) {
    scan s = {.t = L->text, .len = L->len};
    scan_value(&s, start, SIZE_MAX);
    size_t n = count_nodes(root);
    L->pos = calloc(n, sizeof *L->pos);
    if (!L->pos || s.oom) {
        free(s.vals);
        free(s.keys);
        return false;
    }
    size_t k = 0;
    assign_nodes(L, root, &s, &k);
    L->npos = n;
    L->scan_count = s.n;
    free(s.vals);
    free(s.keys);
    qsort(L->pos, n, sizeof *L->pos, cmp_pos);
    return true;
}

static const pos_entry *find_pos(const loader *L, const cJSON *node) {
    if (!L->pos || !node) return NULL;
    pos_entry key = {.node = node};
    return bsearch(&key, L->pos, L->npos, sizeof *L->pos, cmp_pos);
}

/* ------------------------------------------------------------------------------------------ */
/* Messages                                                                                    */

static void fmt_pos(const loader *L, size_t off, char *buf, size_t cap) {
    int line, col;
    cu_scene_line_col(L->text, L->len, off, &line, &col);
    snprintf(buf, cap, "%s:%d:%d", L->name, line, col);
}

static size_t node_off(const loader *L, const cJSON *node, bool at_key) {
    const pos_entry *p = find_pos(L, node);
    if (!p) return 0;
    if (at_key && p->key_off != SIZE_MAX) return p->key_off;
    return p->value_off;
}

static const char *path_or_root(const loader *L) { return L->path_len ? L->path : "top level"; }

__attribute__((format(printf, 4, 5))) static void fail_at(loader *L, const cJSON *node, bool at_key, const char *fmt, ...) {
    if (L->failed) return;
    L->failed = true;
    char where[400], what[300];
    fmt_pos(L, node_off(L, node, at_key), where, sizeof where);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    cu_error_set(L->err, CU_EXIT_INPUT, "%s: %s (%s)", where, what, path_or_root(L));
}

#define MAX_KEY_WARNINGS 20

static void warn_unknown(loader *L, const cJSON *node) {
    L->warnings++;
    if (L->warnings > MAX_KEY_WARNINGS) {
        if (L->warnings == MAX_KEY_WARNINGS + 1)
            CU_WARN("SCENE", "%s: more unknown keys; further ones are not reported", L->name);
        return;
    }
    char where[400];
    fmt_pos(L, node_off(L, node, true), where, sizeof where);
    CU_WARN("SCENE", "%s: unknown key '%s' ignored (%s%s%s)", where, node->string, L->path,
            L->path_len ? "." : "", node->string);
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

/* Shortest decimal form that reads back as the same double ("%.17g" at worst). Integers below
 * 2^53 print without exponent so files stay readable ("8000", not "8e+03"). */
void cu_scene_format_double(char *buf, size_t cap, double v) {
    if (v == 0) {
        snprintf(buf, cap, signbit(v) ? "-0" : "0");
        return;
    }
    if (v == floor(v) && fabs(v) < 9007199254740992.0) {
        snprintf(buf, cap, "%.0f", v);
        return;
    }
    for (int p = 1; p <= 17; p++) {
        snprintf(buf, cap, "%.*g", p, v);
        if (strtod(buf, NULL) == v) return;
    }
}

static void format_float(char *buf, size_t cap, float v) {
    if (v == 0) {
        snprintf(buf, cap, signbit(v) ? "-0" : "0");
        return;
    }
    if (v == floorf(v) && fabsf(v) < 16777216.0f) {
        snprintf(buf, cap, "%.0f", (double)v);
        return;
    }
    for (int p = 1; p <= 9; p++) {
        snprintf(buf, cap, "%.*g", p, (double)v);
        if (strtof(buf, NULL) == v) return;
    }
}

/* ------------------------------------------------------------------------------------------ */
/* Generic load                                                                                */

static const char *json_kind(const cJSON *n) {
    if (cJSON_IsObject(n)) return "an object";
    if (cJSON_IsArray(n)) return "an array";
    if (cJSON_IsString(n)) return "a string";
    if (cJSON_IsNumber(n)) return "a number";
    if (cJSON_IsBool(n)) return "a boolean";
    if (cJSON_IsNull(n)) return "null";
    return "something else";
}

static void load_struct(loader *L, const cu_type *t, void *obj, const cJSON *node);

/* One number into scalar i of field f. */
static void load_number(loader *L, const cu_field *f, void *obj, int i, const cJSON *n) {
    char *p = (char *)obj + f->offset;
    if (f->type == CU_F_BOOL) {
        if (!cJSON_IsBool(n)) {
            fail_at(L, n, false, "expected true or false, found %s", json_kind(n));
            return;
        }
        ((bool *)p)[i] = cJSON_IsTrue(n);
        return;
    }
    if (!cJSON_IsNumber(n)) {
        fail_at(L, n, false, "expected a number, found %s", json_kind(n));
        return;
    }
    double v = n->valuedouble;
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
        cu_scene_format_double(a, sizeof a, v);
        cu_scene_format_double(lo, sizeof lo, f->min);
        cu_scene_format_double(hi, sizeof hi, f->max);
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

static void load_field(loader *L, const cu_field *f, void *obj, const cJSON *n) {
    char *p = (char *)obj + f->offset;
    switch (f->type) {
    case CU_F_STR: {
        if (!cJSON_IsString(n)) {
            fail_at(L, n, false, "expected a string, found %s", json_kind(n));
            return;
        }
        size_t l = strlen(n->valuestring);
        if (f->count <= 0 || l >= (size_t)f->count) {
            fail_at(L, n, false, "string is %zu bytes, longer than the limit of %d", l, f->count > 0 ? f->count - 1 : 0);
            return;
        }
        memcpy(p, n->valuestring, l + 1);
        return;
    }
    case CU_F_ENUM: {
        int v = cJSON_IsString(n) ? cu_reflect_enum_value(f->enums, n->valuestring) : -1;
        if (v < 0) {
            char names[256] = "";
            size_t o = 0;
            for (const cu_enum_item *e = f->enums; e && e->name && o < sizeof names; e++) {
                int w = snprintf(names + o, sizeof names - o, "%s\"%s\"", o ? ", " : "", e->name);
                if (w > 0) o += (size_t)w;
            }
            if (cJSON_IsString(n))
                fail_at(L, n, false, "\"%s\" is not one of %s", n->valuestring, names);
            else
                fail_at(L, n, false, "expected one of %s, found %s", names, json_kind(n));
            return;
        }
        *(int *)p = v;
        return;
    }
    case CU_F_STRUCT:
        load_struct(L, f->sub, p, n);
        return;
    case CU_F_ARRAY: {
        if (!cJSON_IsArray(n)) {
            fail_at(L, n, false, "expected an array, found %s", json_kind(n));
            return;
        }
        int count = 0;
        for (const cJSON *e = n->child; e; e = e->next) {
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
        for (const cJSON *e = n->child; e && !L->failed; e = e->next, i++) {
            void *el = data + (size_t)i * f->sub->size;
            cu_scene_element_defaults(L->scene, f->sub, el);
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
    int sz = cJSON_IsArray(n) ? cJSON_GetArraySize(n) : -1;
    if (sz != f->count) {
        if (sz < 0)
            fail_at(L, n, false, "expected an array of %d numbers, found %s", f->count, json_kind(n));
        else
            fail_at(L, n, false, "expected an array of %d numbers, found %d elements", f->count, sz);
        return;
    }
    int i = 0;
    for (const cJSON *e = n->child; e && !L->failed; e = e->next, i++) {
        size_t old = path_push_index(L, i);
        load_number(L, f, obj, i, e);
        path_pop(L, old);
    }
}

static int cmp_key_node(const void *a, const void *b) {
    const cJSON *x = *(const cJSON *const *)a, *y = *(const cJSON *const *)b;
    int c = strcmp(x->string, y->string);
    if (c) return c;
    uintptr_t px = (uintptr_t)x, py = (uintptr_t)y;
    return px < py ? -1 : px > py;
}

/* Refuses a key given twice: cJSON keeps both and would silently use the first. Sorting keeps
 * this O(n log n) for objects with very many keys. The later occurrence (in the file) is named. */
static void check_duplicate_keys(loader *L, const cJSON *node) {
    int n = 0;
    for (const cJSON *c = node->child; c; c = c->next) n++;
    if (n < 2) return;
    const cJSON **v = malloc((size_t)n * sizeof *v);
    if (!v) {
        fail_at(L, node, false, "out of memory");
        return;
    }
    int i = 0;
    for (const cJSON *c = node->child; c; c = c->next) v[i++] = c;
    qsort(v, (size_t)n, sizeof *v, cmp_key_node);
    const cJSON *dup = NULL;
    size_t dup_off = SIZE_MAX;
    for (i = 1; i < n; i++) {
        if (strcmp(v[i - 1]->string, v[i]->string) == 0) {
            size_t a = node_off(L, v[i - 1], true), b = node_off(L, v[i], true);
            const cJSON *later = a > b ? v[i - 1] : v[i];
            size_t lo = a > b ? a : b;
            if (lo < dup_off) {
                dup_off = lo;
                dup = later;
            }
        }
    }
    free(v);
    if (dup) {
        size_t old = path_push_key(L, dup->string);
        fail_at(L, dup, true, "duplicate key '%s'", dup->string);
        path_pop(L, old);
    }
}

static void load_struct(loader *L, const cu_type *t, void *obj, const cJSON *node) {
    if (L->failed) return;
    if (!cJSON_IsObject(node)) {
        fail_at(L, node, false, "expected an object, found %s", json_kind(node));
        return;
    }
    check_duplicate_keys(L, node);
    if (L->failed) return;
    for (const cJSON *c = node->child; c; c = c->next)
        if (!cu_reflect_field(t, c->string)) warn_unknown(L, c);
    for (int k = 0; k < t->field_count && !L->failed; k++) {
        const cu_field *f = &t->fields[k];
        const cJSON *c = cJSON_GetObjectItemCaseSensitive(node, f->name);
        if (!c) {
            if (f->flags & CU_FIELD_REQUIRED) fail_at(L, node, false, "missing required key '%s'", f->name);
            continue;
        }
        if ((f->flags & CU_FIELD_PRESENCE) && f->present_offset) {
            bool yes = true;
            memcpy((char *)obj + f->present_offset, &yes, sizeof yes);
        }
        size_t old = path_push_key(L, f->name);
        cu_scene_before_field(L->scene, t, obj, f);
        load_field(L, f, obj, c);
        path_pop(L, old);
    }
    if (!L->failed) {
        cu_scene_check_ctx ctx = {L, node};
        cu_scene_validate(&ctx, t, obj);
    }
}

/* Hooks for scene_check.c: child lookup, positions, failures. */
const void *cu_scene_check_child(const cu_scene_check_ctx *c, const char *key) {
    return cJSON_GetObjectItemCaseSensitive((const cJSON *)c->node, key);
}

const void *cu_scene_check_element(const void *array_node, int i) {
    return cJSON_GetArrayItem((const cJSON *)array_node, i);
}

void cu_scene_check_fail(const cu_scene_check_ctx *c, const void *node, const char *key, const char *fmt, ...) {
    loader *L = c->loader;
    if (L->failed) return;
    char what[300];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    size_t old = key ? path_push_key(L, key) : L->path_len;
    fail_at(L, node ? (const cJSON *)node : (const cJSON *)c->node, false, "%s", what);
    path_pop(L, old);
}

/* ------------------------------------------------------------------------------------------ */
/* Entry points                                                                                */

static cu_status load_text(cu_scene *s, const char *text, size_t len, const char *name, cu_error *err) {
    cu_error_clear(err);
    memset(s, 0, sizeof *s);
    if (len > CU_MAX_SCENE_BYTES) {
        cu_error_set(err, CU_EXIT_INPUT, "%s:1:1: scene is %zu bytes, larger than the limit of %u bytes", name, len,
                     (unsigned)CU_MAX_SCENE_BYTES);
        return CU_EXIT_INPUT;
    }
    loader L = {.name = name, .text = text, .len = len, .err = err, .scene = s};
    size_t deep = cu_scene_depth_check(text, len, CU_MAX_JSON_DEPTH);
    if (deep != SIZE_MAX) {
        char where[400];
        fmt_pos(&L, deep, where, sizeof where);
        cu_error_set(err, CU_EXIT_INPUT, "%s: nesting deeper than %d levels", where, CU_MAX_JSON_DEPTH);
        return CU_EXIT_INPUT;
    }
    const char *end = NULL;
    /* Not cJSON's require_null_terminated: with a length it wants a NUL inside the buffer. */
    /* cJSON resets a global error record on every parse: serialise parses so that scenes loaded
     * on two threads (hot reload beside the main thread) do not race on it. */
    static pthread_mutex_t parse_lock = PTHREAD_MUTEX_INITIALIZER;
    pthread_mutex_lock(&parse_lock);
    cJSON *root = cJSON_ParseWithLengthOpts(text, len, &end, 0);
    pthread_mutex_unlock(&parse_lock);
    if (root) {
        size_t after = end && end >= text && end <= text + len ? skip_ws(text, len, (size_t)(end - text)) : len;
        if (after < len) {
            char where[400];
            fmt_pos(&L, after, where, sizeof where);
            cu_error_set(err, CU_EXIT_INPUT, "%s: JSON syntax error: text after the end of the scene", where);
            cJSON_Delete(root);
            return CU_EXIT_INPUT;
        }
    }
    if (!root) {
        size_t off = end && end >= text && end <= text + len ? (size_t)(end - text) : 0;
        char where[400];
        fmt_pos(&L, off, where, sizeof where);
        if (off >= len)
            cu_error_set(err, CU_EXIT_INPUT, "%s: JSON syntax error: unexpected end of file", where);
        else
            cu_error_set(err, CU_EXIT_INPUT, "%s: JSON syntax error near '%.*s'", where,
                         (int)(len - off < 12 ? len - off : 12), text + off); /* text need not end in NUL */
        return CU_EXIT_INPUT;
    }
    size_t start = 0;
    if (len >= 3 && (unsigned char)text[0] == 0xEF && (unsigned char)text[1] == 0xBB && (unsigned char)text[2] == 0xBF)
        start = 3;
    if (!build_positions(&L, root, start)) {
        cJSON_Delete(root);
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", name);
        return CU_EXIT_IO;
    }
    /* The version decides how the rest reads, so it is checked before anything else. */
    const cJSON *ver = cJSON_IsObject(root) ? cJSON_GetObjectItemCaseSensitive(root, "version") : NULL;
    if (ver && (!cJSON_IsNumber(ver) || ver->valuedouble != CU_SCENE_VERSION)) {
        L.path_len = 0;
        path_push_key(&L, "version");
        if (cJSON_IsNumber(ver))
            fail_at(&L, ver, false, "unsupported scene version %.17g (this build reads version %d)", ver->valuedouble,
                    CU_SCENE_VERSION);
        else
            fail_at(&L, ver, false, "version must be the number %d, found %s", CU_SCENE_VERSION, json_kind(ver));
    } else {
        cu_reflect_defaults(&cu_type_scene, s);
        load_struct(&L, &cu_type_scene, s, root);
    }
    cJSON_Delete(root);
    free(L.pos);
    if (L.failed) {
        cu_reflect_free(&cu_type_scene, s);
        memset(s, 0, sizeof *s);
        return err ? err->status : CU_EXIT_INPUT;
    }
    return 0;
}

cu_status cu_scene_load_memory(cu_scene *s, const char *text, size_t len, const char *name, cu_error *err) {
    return load_text(s, text ? text : "", text ? len : 0, name ? name : "<memory>", err);
}

cu_status cu_scene_load_file(cu_scene *s, const char *path, cu_error *err) {
    memset(s, 0, sizeof *s);
    /* The path is kept for resolving the files the scene names: never keep a truncated one. */
    if (strlen(path) >= sizeof s->path) {
        cu_error_set(err, CU_EXIT_INPUT, "%.64s...: scene path longer than %zu bytes", path, sizeof s->path - 1);
        return CU_EXIT_INPUT;
    }
    struct stat st;
    if (stat(path, &st) == 0 && S_ISREG(st.st_mode) && (uint64_t)st.st_size > CU_MAX_SCENE_BYTES) {
        cu_error_set(err, CU_EXIT_INPUT, "%s:1:1: scene is %llu bytes, larger than the limit of %u bytes", path,
                     (unsigned long long)st.st_size, (unsigned)CU_MAX_SCENE_BYTES);
        return CU_EXIT_INPUT;
    }
    if (stat(path, &st) == 0 && S_ISDIR(st.st_mode)) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: is a folder, not a scene file", path);
        return CU_EXIT_INPUT;
    }
    size_t len = 0;
    char *text = cu_read_file(path, &len, CU_MAX_SCENE_BYTES, err);
    if (!text) return err ? err->status : CU_EXIT_IO;
    cu_status rc = load_text(s, text, len, path, err);
    free(text);
    if (rc == 0) snprintf(s->path, sizeof s->path, "%s", path);
    return rc;
}

cu_status cu_scene_load_default(cu_scene *s, cu_error *err) {
    const char *t = cu_scene_default_text();
    return load_text(s, t, strlen(t), "<default scene>", err);
}

void cu_scene_free(cu_scene *s) {
    if (!s) return;
    cu_reflect_free(&cu_type_scene, s);
    memset(s, 0, sizeof *s);
}

/* ------------------------------------------------------------------------------------------ */
/* Canonical save                                                                              */

typedef struct emitter {
    char *buf;
    size_t len, cap;
    bool oom;
} emitter;

static void put(emitter *e, const char *s, size_t n) {
    if (e->oom) return;
    if (e->len + n + 1 > e->cap) {
        size_t nc = e->cap ? e->cap : 4096;
        while (nc < e->len + n + 1) nc *= 2;
        char *nb = realloc(e->buf, nc);
        if (!nb) {
            e->oom = true;
            return;
        }
        e->buf = nb;
        e->cap = nc;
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
    case CU_F_F32: format_float(tmp, sizeof tmp, ((const float *)p)[i]); break;
    case CU_F_F64: cu_scene_format_double(tmp, sizeof tmp, ((const double *)p)[i]); break;
    default: tmp[0] = 0; break;
    }
    puts_(e, tmp);
}

/* Leaf types (no nested objects or arrays of objects) are written on one line. */
static bool type_is_leaf(const cu_type *t) {
    for (int k = 0; k < t->field_count; k++)
        if (t->fields[k].type == CU_F_STRUCT || t->fields[k].type == CU_F_ARRAY) return false;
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

static void emit_struct(emitter *e, const cu_scene *s, const cu_type *t, const void *obj, const void *base, int level);

/* Writes the value of f (no key). */
static void emit_value(emitter *e, const cu_scene *s, const cu_type *t, const cu_field *f, const void *obj,
                       const void *base, int level) {
    const char *p = (const char *)obj + f->offset;
    switch (f->type) {
    case CU_F_STR: put_string(e, p); return;
    case CU_F_ENUM: {
        const char *nm = cu_reflect_enum_name(f->enums, *(const int *)p);
        put_string(e, nm ? nm : "");
        return;
    }
    case CU_F_STRUCT: {
        const void *fb = base ? (const char *)base + f->offset : cu_scene_field_base(s, t, obj, f);
        emit_struct(e, s, f->sub, p, fb, level);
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
            emit_struct(e, s, f->sub, data + (size_t)i * f->sub->size, NULL, leaf ? -1 : level + 1);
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

static bool field_saved(const cu_scene *s, const cu_type *t, const cu_field *f, const void *obj, const void *base) {
    (void)s;
    (void)t;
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
static void emit_struct(emitter *e, const cu_scene *s, const cu_type *t, const void *obj, const void *base, int level) {
    bool one_line = level < 0 || type_is_leaf(t);
    int n = 0;
    for (int k = 0; k < t->field_count; k++)
        if (field_saved(s, t, &t->fields[k], obj, base)) n++;
    if (n == 0) {
        puts_(e, "{}");
        return;
    }
    puts_(e, one_line ? "{" : "{\n");
    int w = 0;
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (!field_saved(s, t, f, obj, base)) continue;
        if (!one_line) indent(e, level + 1);
        put_string(e, f->name);
        puts_(e, ": ");
        emit_value(e, s, t, f, obj, base, one_line ? -1 : level + 1);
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

char *cu_scene_to_json(const cu_scene *s) {
    emitter e = {0};
    emit_struct(&e, s, &cu_type_scene, s, NULL, 0);
    puts_(&e, "\n");
    if (e.oom) {
        free(e.buf);
        return NULL;
    }
    return e.buf;
}

cu_status cu_scene_save_file(const cu_scene *s, const char *path, cu_error *err) {
    char *text = cu_scene_to_json(s);
    if (!text) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory while writing the scene", path);
        return CU_EXIT_IO;
    }
    cu_remove_stale_temps(path); /* issue 13: what a killed earlier save left */
    cu_status rc = cu_write_file_atomic(path, text, strlen(text), err);
    free(text);
    return rc;
}
