/* doc_json.c — the positioned JSON reader of doc.h.
 *
 * cJSON gives no positions, so errors would have no line and column. Two passes over the text
 * fix that: before cJSON runs, a bracket counter refuses nesting deeper than the caller's limit
 * (cJSON recurses, and its own limit is 1000); after cJSON accepted the text, a scanner records
 * the offsets of every value (its first byte, the byte after it, and its key) in document order.
 * Walking the cJSON tree in the same pre-order pairs each node with its offsets. The strings stay
 * cJSON's: the tree is kept until cu_doc_free.
 */
#include <cJSON.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "doc/doc.h"

void cu_doc_line_col(const char *text, size_t len, size_t off, int *line, int *col) {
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

/* One pass over the text's brackets, strings skipped so brackets inside them do not count: the
 * offset of the first bracket deeper than max_depth (SIZE_MAX: none; max_depth < 0: not looked
 * for), and whether the text ends inside a string or an open array or object (a file cut short). */
static size_t scan_brackets(const char *t, size_t len, int max_depth, bool *ends_open) {
    long depth = 0;
    bool in_str = false;
    size_t deep = SIZE_MAX;
    for (size_t i = 0; i < len; i++) {
        char c = t[i];
        if (in_str) {
            if (c == '\\') i++;
            else if (c == '"') in_str = false;
            continue;
        }
        if (c == '"') in_str = true;
        else if (c == '[' || c == '{') {
            if (++depth > max_depth && max_depth >= 0 && deep == SIZE_MAX) {
                deep = i;
                if (!ends_open) return deep;
            }
        } else if (c == ']' || c == '}') {
            depth--;
        }
    }
    if (ends_open) *ends_open = in_str || depth > 0;
    return deep;
}

size_t cu_doc_depth_check(const char *t, size_t len, int max_depth) { return scan_brackets(t, len, max_depth, NULL); }

/* Whether the text ends inside a string or an open array or object (a file cut short). */
static bool ends_open(const char *t, size_t len) {
    bool open = false;
    scan_brackets(t, len, -1, &open);
    return open;
}

/* Whether offset off lies directly inside an object, after its '{' or a ',' (where a key must come). */
static bool wants_key(const char *t, size_t len, size_t off) {
    char stack[256];
    long depth = 0;
    bool in_str = false;
    char last = 0; /* last byte outside strings and white space */
    if (off > len) off = len;
    for (size_t i = 0; i < off; i++) {
        char c = t[i];
        if (in_str) {
            if (c == '\\') i++;
            else if (c == '"') in_str = false;
            continue;
        }
        if ((unsigned char)c <= 32) continue;
        last = c;
        if (c == '"') in_str = true;
        else if (c == '[' || c == '{') {
            if (depth < (long)sizeof stack) stack[depth] = c;
            depth++;
        } else if ((c == ']' || c == '}') && depth > 0) {
            depth--;
        }
    }
    if (in_str || depth <= 0 || depth > (long)sizeof stack || stack[depth - 1] != '{') return false;
    return last == '{' || last == ',';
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
    size_t *vals, *ends, *keys;
    size_t n, cap;
    bool oom;
} scan;

static size_t scan_record(scan *s, size_t v, size_t k) {
    if (s->n == s->cap) {
        size_t c1 = s->cap, c2 = s->cap, c3 = s->cap;
        if (!cu_grow((void **)&s->vals, &c1, s->n + 1, sizeof *s->vals, 256, 0) ||
            !cu_grow((void **)&s->ends, &c2, s->n + 1, sizeof *s->ends, 256, 0) ||
            !cu_grow((void **)&s->keys, &c3, s->n + 1, sizeof *s->keys, 256, 0)) {
            s->oom = true;
            return SIZE_MAX;
        }
        s->cap = c1;
    }
    s->vals[s->n] = v;
    s->ends[s->n] = v;
    s->keys[s->n] = k;
    return s->n++;
}

static size_t scan_value_at(scan *s, size_t i);

static size_t scan_value(scan *s, size_t i, size_t key) {
    i = skip_ws(s->t, s->len, i);
    if (i >= s->len || s->oom) return s->len;
    size_t idx = scan_record(s, i, key);
    if (idx == SIZE_MAX) return s->len;
    size_t end = scan_value_at(s, i);
    s->ends[idx] = end;
    return end;
}

/* The value starting at i (text cJSON accepted, so the grammar holds; bounds are still checked
 * everywhere). Recursion depth is bounded by the depth check. Returns the offset after it. */
static size_t scan_value_at(scan *s, size_t i) {
    const char *t = s->t;
    size_t len = s->len;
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

static size_t count_nodes(const cJSON *n) {
    size_t c = 1;
    for (const cJSON *ch = n->child; ch; ch = ch->next) c += count_nodes(ch);
    return c;
}

static cu_doc_node *convert(cu_doc *doc, const cJSON *n, const scan *s, size_t *k) {
    size_t i = (*k)++;
    cu_doc_node *d = &doc->nodes[i];
    d->off = i < s->n ? s->vals[i] : 0;
    d->end = i < s->n ? s->ends[i] : 0;
    d->key_off = i < s->n && s->keys[i] != SIZE_MAX ? s->keys[i] : d->off;
    d->key = n->string;
    if (cJSON_IsObject(n)) d->kind = CU_DOC_OBJECT;
    else if (cJSON_IsArray(n)) d->kind = CU_DOC_ARRAY;
    else if (cJSON_IsString(n)) {
        d->kind = CU_DOC_STRING;
        d->str = n->valuestring;
    } else if (cJSON_IsNumber(n)) {
        d->kind = CU_DOC_NUMBER;
        d->num = n->valuedouble;
    } else if (cJSON_IsBool(n)) {
        d->kind = CU_DOC_BOOL;
        d->boolean = cJSON_IsTrue(n);
    } else {
        d->kind = CU_DOC_NULL;
    }
    cu_doc_node **tail = &d->child;
    for (const cJSON *ch = n->child; ch; ch = ch->next) {
        cu_doc_node *c = convert(doc, ch, s, k);
        *tail = c;
        tail = &c->next;
        d->count++;
    }
    return d;
}

cu_status cu_doc_parse(cu_doc *doc, const char *text, size_t len, const char *name, int max_depth,
                       cu_doc_problem *problem) {
    memset(doc, 0, sizeof *doc);
    cu_doc_problem scratch;
    if (!problem) problem = &scratch;
    memset(problem, 0, sizeof *problem);
    const char *nm = name ? name : "<memory>";
    size_t nl = strlen(nm);
    doc->name = malloc(nl + 1);
    doc->text = malloc(len + 1);
    if (!doc->name || !doc->text) {
        problem->kind = CU_DOC_NO_MEMORY;
        return CU_EXIT_IO;
    }
    memcpy(doc->name, nm, nl + 1);
    if (len) memcpy(doc->text, text, len);
    doc->text[len] = 0;
    doc->len = len;
    const char *t = doc->text;
    size_t deep = cu_doc_depth_check(t, len, max_depth);
    if (deep != SIZE_MAX) {
        problem->kind = CU_DOC_TOO_DEEP;
        problem->off = deep;
        return CU_EXIT_INPUT;
    }
    const char *end = NULL;
    /* Not cJSON's require_null_terminated: with a length it wants a NUL inside the buffer. */
    /* cJSON resets a global error record on every parse: serialise parses so that documents read
     * on two threads (hot reload beside the main thread) do not race on it. */
    static pthread_mutex_t parse_lock = PTHREAD_MUTEX_INITIALIZER;
    pthread_mutex_lock(&parse_lock);
    cJSON *root = cJSON_ParseWithLengthOpts(t, len, &end, 0);
    pthread_mutex_unlock(&parse_lock);
    if (!root) {
        problem->kind = CU_DOC_SYNTAX;
        problem->off = end && end >= t && end <= t + len ? (size_t)(end - t) : 0;
        problem->truncated = ends_open(t, len);
        problem->wants_key = wants_key(t, len, problem->off);
        return CU_EXIT_INPUT;
    }
    doc->parsed = root;
    size_t after = end && end >= t && end <= t + len ? skip_ws(t, len, (size_t)(end - t)) : len;
    if (after < len) {
        problem->kind = CU_DOC_TRAILING;
        problem->off = after;
        return CU_EXIT_INPUT;
    }
    size_t start = 0;
    if (len >= 3 && (unsigned char)t[0] == 0xEF && (unsigned char)t[1] == 0xBB && (unsigned char)t[2] == 0xBF)
        start = 3;
    scan s = {.t = t, .len = len};
    scan_value(&s, start, SIZE_MAX);
    size_t n = count_nodes(root);
    doc->nodes = s.oom ? NULL : calloc(n, sizeof *doc->nodes);
    if (!doc->nodes) {
        free(s.vals);
        free(s.ends);
        free(s.keys);
        problem->kind = CU_DOC_NO_MEMORY;
        return CU_EXIT_IO;
    }
    size_t k = 0;
    doc->root = convert(doc, root, &s, &k);
    doc->node_count = n;
    free(s.vals);
    free(s.ends);
    free(s.keys);
    return 0;
}

void cu_doc_free(cu_doc *doc) {
    if (!doc) return;
    cJSON_Delete(doc->parsed);
    free(doc->nodes);
    free(doc->text);
    free(doc->name);
    memset(doc, 0, sizeof *doc);
}

const cu_doc_node *cu_doc_find(const cu_doc_node *obj, const char *key) {
    if (!obj || obj->kind != CU_DOC_OBJECT) return NULL;
    for (const cu_doc_node *m = obj->child; m; m = m->next)
        if (strcmp(m->key, key) == 0) return m;
    return NULL;
}

cu_doc_node *cu_doc_get(cu_doc_node *obj, const char *key) {
    cu_doc_node *m = (cu_doc_node *)cu_doc_find(obj, key);
    if (m) m->used = true;
    return m;
}

const cu_doc_node *cu_doc_element(const cu_doc_node *arr, int i) {
    if (!arr || arr->kind != CU_DOC_ARRAY || i < 0) return NULL;
    const cu_doc_node *e = arr->child;
    while (e && i-- > 0) e = e->next;
    return e;
}

static int cmp_key_node(const void *a, const void *b) {
    const cu_doc_node *x = *(const cu_doc_node *const *)a, *y = *(const cu_doc_node *const *)b;
    int c = strcmp(x->key, y->key);
    if (c) return c;
    return (x->key_off > y->key_off) - (x->key_off < y->key_off);
}

/* Sorting keeps this O(n log n) for objects with very many keys. */
const cu_doc_node *cu_doc_duplicate_key(const cu_doc_node *obj) {
    if (!obj || obj->kind != CU_DOC_OBJECT || obj->count < 2) return NULL;
    const cu_doc_node **v = malloc((size_t)obj->count * sizeof *v);
    if (!v) return NULL;
    int n = 0;
    for (const cu_doc_node *c = obj->child; c; c = c->next) v[n++] = c;
    qsort(v, (size_t)n, sizeof *v, cmp_key_node);
    const cu_doc_node *dup = NULL;
    for (int i = 1; i < n; i++)
        if (strcmp(v[i - 1]->key, v[i]->key) == 0 && (!dup || v[i]->key_off < dup->key_off)) dup = v[i];
    free(v);
    return dup;
}

const cu_doc_node *cu_doc_first_duplicate_key(const cu_doc_node *node) {
    if (!node) return NULL;
    const cu_doc_node *best = cu_doc_duplicate_key(node);
    for (const cu_doc_node *c = node->child; c; c = c->next) {
        const cu_doc_node *d = cu_doc_first_duplicate_key(c);
        if (d && (!best || d->key_off < best->key_off)) best = d;
    }
    return best;
}

const char *cu_doc_kind_name(cu_doc_kind k) {
    static const char *names[] = {"null", "a boolean", "a number", "a string", "an array", "an object"};
    return (unsigned)k < 6 ? names[k] : "something else";
}

void cu_doc_where_off(const cu_doc *doc, size_t off, char *buf, size_t cap) {
    int l, c;
    cu_doc_line_col(doc->text, doc->len, off, &l, &c);
    snprintf(buf, cap, "%s:%d:%d", doc->name, l, c);
}

void cu_doc_where(const cu_doc *doc, const cu_doc_node *node, bool at_key, char *buf, size_t cap) {
    cu_doc_where_off(doc, node ? (at_key ? node->key_off : node->off) : 0, buf, cap);
}

cu_status cu_doc_fail(const cu_doc *doc, const cu_doc_node *node, cu_error *err, const char *fmt, ...) {
    char where[600], what[400];
    cu_doc_where(doc, node, false, where, sizeof where);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    cu_error_set(err, CU_EXIT_INPUT, "%s: %s", where, what);
    return CU_EXIT_INPUT;
}

void cu_doc_format_double(char *buf, size_t cap, double v) {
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

void cu_doc_format_float(char *buf, size_t cap, float v) {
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
