/* pjson.c — the positioned JSON reader of pjson.h (strict RFC 8259, bounded depth). */
#include "playthrough/pjson.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct parser {
    const char *t;
    size_t len, i;
    const char *name;
    cu_error *err;
    bool failed;
} parser;

static void line_col(const char *t, size_t len, size_t off, int *line, int *col) {
    int l = 1, c = 1;
    if (off > len) off = len;
    for (size_t k = 0; k < off; k++) {
        if (t[k] == '\n') {
            l++;
            c = 1;
        } else {
            c++;
        }
    }
    *line = l;
    *col = c;
}

static void perr(parser *p, size_t off, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void perr(parser *p, size_t off, const char *fmt, ...) {
    if (p->failed) return;
    p->failed = true;
    int l, c;
    line_col(p->t, p->len, off, &l, &c);
    char what[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    cu_error_set(p->err, CU_EXIT_INPUT, "%s:%d:%d: %s", p->name, l, c, what);
}

static void ws(parser *p) {
    while (p->i < p->len) {
        char c = p->t[p->i];
        if (c == ' ' || c == '\t' || c == '\n' || c == '\r') p->i++;
        else break;
    }
}

static void node_free(cu_pj *n) {
    while (n) {
        cu_pj *next = n->next;
        node_free(n->child);
        free(n->key);
        free(n->str);
        free(n);
        n = next;
    }
}

static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static void put_utf8(char *o, size_t *n, unsigned cp) {
    if (cp < 0x80) o[(*n)++] = (char)cp;
    else if (cp < 0x800) {
        o[(*n)++] = (char)(0xC0 | (cp >> 6));
        o[(*n)++] = (char)(0x80 | (cp & 0x3F));
    } else if (cp < 0x10000) {
        o[(*n)++] = (char)(0xE0 | (cp >> 12));
        o[(*n)++] = (char)(0x80 | ((cp >> 6) & 0x3F));
        o[(*n)++] = (char)(0x80 | (cp & 0x3F));
    } else {
        o[(*n)++] = (char)(0xF0 | (cp >> 18));
        o[(*n)++] = (char)(0x80 | ((cp >> 12) & 0x3F));
        o[(*n)++] = (char)(0x80 | ((cp >> 6) & 0x3F));
        o[(*n)++] = (char)(0x80 | (cp & 0x3F));
    }
}

/* At an opening quote; returns a malloc'd decoded string or NULL (error set). */
static char *parse_string(parser *p) {
    size_t start = p->i;
    p->i++;
    size_t cap = 16, n = 0;
    char *o = malloc(cap);
    if (!o) {
        perr(p, start, "out of memory");
        return NULL;
    }
    for (;;) {
        if (p->i >= p->len) {
            perr(p, start, "unterminated string");
            break;
        }
        if (n + 8 >= cap) {
            cap *= 2;
            char *no = realloc(o, cap);
            if (!no) {
                perr(p, start, "out of memory");
                break;
            }
            o = no;
        }
        unsigned char c = (unsigned char)p->t[p->i];
        if (c == '"') {
            p->i++;
            o[n] = 0;
            return o;
        }
        if (c < 0x20) {
            perr(p, p->i, "control character in string");
            break;
        }
        if (c != '\\') {
            o[n++] = (char)c;
            p->i++;
            continue;
        }
        size_t esc = p->i;
        if (p->i + 1 >= p->len) {
            perr(p, start, "unterminated string");
            break;
        }
        char e = p->t[p->i + 1];
        p->i += 2;
        switch (e) {
        case '"': o[n++] = '"'; break;
        case '\\': o[n++] = '\\'; break;
        case '/': o[n++] = '/'; break;
        case 'b': o[n++] = '\b'; break;
        case 'f': o[n++] = '\f'; break;
        case 'n': o[n++] = '\n'; break;
        case 'r': o[n++] = '\r'; break;
        case 't': o[n++] = '\t'; break;
        case 'u': {
            unsigned cp = 0;
            for (int k = 0; k < 4; k++) {
                int h = p->i < p->len ? hexval(p->t[p->i]) : -1;
                if (h < 0) {
                    perr(p, esc, "bad \\u escape");
                    free(o);
                    return NULL;
                }
                cp = cp * 16 + (unsigned)h;
                p->i++;
            }
            if (cp >= 0xD800 && cp <= 0xDFFF) cp = 0xFFFD; /* lone surrogates: replacement char */
            put_utf8(o, &n, cp);
            break;
        }
        default:
            perr(p, esc, "bad escape '\\%c'", e);
            free(o);
            return NULL;
        }
    }
    free(o);
    return NULL;
}

static bool is_digit(char c) { return c >= '0' && c <= '9'; }

static cu_pj *parse_value(parser *p, int depth);
static cu_pj *parse_value_at(parser *p, int depth);

static cu_pj *new_node(parser *p, cu_pj_kind k, size_t off) {
    cu_pj *n = calloc(1, sizeof *n);
    if (!n) {
        perr(p, off, "out of memory");
        return NULL;
    }
    n->kind = k;
    n->off = n->key_off = off;
    return n;
}

static cu_pj *parse_container(parser *p, int depth, bool object) {
    size_t start = p->i;
    if (depth >= CU_PJ_MAX_DEPTH) {
        perr(p, start, "nesting deeper than %d", CU_PJ_MAX_DEPTH);
        return NULL;
    }
    cu_pj *n = new_node(p, object ? CU_PJ_OBJECT : CU_PJ_ARRAY, start);
    if (!n) return NULL;
    char close = object ? '}' : ']';
    p->i++;
    ws(p);
    if (p->i < p->len && p->t[p->i] == close) {
        p->i++;
        return n;
    }
    cu_pj **tail = &n->child;
    for (;;) {
        ws(p);
        char *key = NULL;
        size_t key_off = p->i;
        if (object) {
            if (p->i >= p->len || p->t[p->i] != '"') {
                perr(p, p->i, p->i >= p->len ? "unexpected end of file in object" : "expected a \"key\"");
                break;
            }
            key = parse_string(p);
            if (!key) break;
            for (cu_pj *m = n->child; m; m = m->next)
                if (strcmp(m->key, key) == 0) {
                    perr(p, key_off, "duplicate key \"%s\"", key);
                    break;
                }
            if (p->failed) {
                free(key);
                break;
            }
            ws(p);
            if (p->i >= p->len || p->t[p->i] != ':') {
                perr(p, p->i, "expected ':' after key \"%s\"", key);
                free(key);
                break;
            }
            p->i++;
        }
        cu_pj *v = parse_value(p, depth + 1);
        if (!v) {
            free(key);
            break;
        }
        if (object) {
            v->key = key;
            v->key_off = key_off;
        }
        *tail = v;
        tail = &v->next;
        n->count++;
        ws(p);
        if (p->i < p->len && p->t[p->i] == ',') {
            p->i++;
            continue;
        }
        if (p->i < p->len && p->t[p->i] == close) {
            p->i++;
            return n;
        }
        perr(p, p->i, p->i >= p->len ? "unexpected end of file (missing '%c')" : "expected ',' or '%c'", close);
        break;
    }
    node_free(n);
    return NULL;
}

static cu_pj *parse_value_at(parser *p, int depth);

static cu_pj *parse_value(parser *p, int depth) {
    cu_pj *n = parse_value_at(p, depth);
    if (n) n->end = p->i;
    return n;
}

static cu_pj *parse_value_at(parser *p, int depth) {
    ws(p);
    if (p->i >= p->len) {
        perr(p, p->i, "unexpected end of file (expected a value)");
        return NULL;
    }
    size_t start = p->i;
    char c = p->t[p->i];
    if (c == '{' || c == '[') return parse_container(p, depth, c == '{');
    if (c == '"') {
        char *s = parse_string(p);
        if (!s) return NULL;
        cu_pj *n = new_node(p, CU_PJ_STRING, start);
        if (!n) {
            free(s);
            return NULL;
        }
        n->str = s;
        return n;
    }
    static const struct { const char *word; cu_pj_kind kind; bool b; } words[] = {
        {"true", CU_PJ_BOOL, true}, {"false", CU_PJ_BOOL, false}, {"null", CU_PJ_NULL, false}};
    for (size_t k = 0; k < 3; k++) {
        size_t wl = strlen(words[k].word);
        if (p->len - p->i >= wl && memcmp(p->t + p->i, words[k].word, wl) == 0) {
            p->i += wl;
            cu_pj *n = new_node(p, words[k].kind, start);
            if (n) n->boolean = words[k].b;
            return n;
        }
    }
    if (c == '-' || is_digit(c)) {
        size_t i = p->i;
        if (p->t[i] == '-') i++;
        if (i >= p->len || !is_digit(p->t[i])) {
            perr(p, start, "bad number");
            return NULL;
        }
        if (p->t[i] == '0' && i + 1 < p->len && is_digit(p->t[i + 1])) {
            perr(p, start, "bad number (leading zero)");
            return NULL;
        }
        while (i < p->len && is_digit(p->t[i])) i++;
        if (i < p->len && p->t[i] == '.') {
            i++;
            if (i >= p->len || !is_digit(p->t[i])) {
                perr(p, start, "bad number (digit expected after '.')");
                return NULL;
            }
            while (i < p->len && is_digit(p->t[i])) i++;
        }
        if (i < p->len && (p->t[i] == 'e' || p->t[i] == 'E')) {
            i++;
            if (i < p->len && (p->t[i] == '+' || p->t[i] == '-')) i++;
            if (i >= p->len || !is_digit(p->t[i])) {
                perr(p, start, "bad number (digit expected in exponent)");
                return NULL;
            }
            while (i < p->len && is_digit(p->t[i])) i++;
        }
        char buf[64];
        size_t nl = i - p->i;
        if (nl >= sizeof buf) {
            perr(p, start, "number too long");
            return NULL;
        }
        memcpy(buf, p->t + p->i, nl);
        buf[nl] = 0;
        errno = 0;
        double v = strtod(buf, NULL);
        if (!isfinite(v)) {
            perr(p, start, "number out of range");
            return NULL;
        }
        p->i = i;
        cu_pj *n = new_node(p, CU_PJ_NUMBER, start);
        if (n) n->num = v;
        return n;
    }
    perr(p, start, "unexpected character '%c'", (c >= 32 && c < 127) ? c : '?');
    return NULL;
}

cu_status cu_pj_parse(cu_pj_doc *doc, const char *text, size_t len, const char *name, cu_error *err) {
    memset(doc, 0, sizeof *doc);
    snprintf(doc->name, sizeof doc->name, "%s", name ? name : "<memory>");
    doc->text = malloc(len + 1);
    if (!doc->text) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", doc->name);
        return CU_EXIT_IO;
    }
    memcpy(doc->text, text, len);
    doc->text[len] = 0;
    doc->len = len;
    parser p = {.t = doc->text, .len = len, .name = doc->name, .err = err};
    if (memchr(doc->text, 0, len)) {
        perr(&p, (size_t)((const char *)memchr(doc->text, 0, len) - doc->text), "NUL byte in file");
        return CU_EXIT_INPUT;
    }
    if (len >= 3 && (unsigned char)text[0] == 0xEF && (unsigned char)text[1] == 0xBB && (unsigned char)text[2] == 0xBF)
        p.i = 3; /* UTF-8 byte order mark */
    doc->root = parse_value(&p, 0);
    if (doc->root) {
        ws(&p);
        if (p.i < p.len) perr(&p, p.i, "trailing characters after the JSON value");
    }
    if (p.failed) {
        node_free(doc->root);
        doc->root = NULL;
        return CU_EXIT_INPUT;
    }
    return 0;
}

void cu_pj_doc_free(cu_pj_doc *doc) {
    if (!doc) return;
    node_free(doc->root);
    free(doc->text);
    memset(doc, 0, sizeof *doc);
}

cu_pj *cu_pj_get(cu_pj *obj, const char *key) {
    if (!obj || obj->kind != CU_PJ_OBJECT) return NULL;
    for (cu_pj *m = obj->child; m; m = m->next)
        if (strcmp(m->key, key) == 0) {
            m->used = true;
            return m;
        }
    return NULL;
}

void cu_pj_where(const cu_pj_doc *doc, const cu_pj *node, bool at_key, char *buf, size_t cap) {
    int l = 1, c = 1;
    if (node) line_col(doc->text, doc->len, at_key ? node->key_off : node->off, &l, &c);
    snprintf(buf, cap, "%s:%d:%d", doc->name, l, c);
}

cu_status cu_pj_fail(const cu_pj_doc *doc, const cu_pj *node, cu_error *err, const char *fmt, ...) {
    char where[600], what[400];
    cu_pj_where(doc, node, false, where, sizeof where);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    cu_error_set(err, CU_EXIT_INPUT, "%s: %s", where, what);
    return CU_EXIT_INPUT;
}

const char *cu_pj_kind_name(cu_pj_kind k) {
    static const char *names[] = {"null", "a boolean", "a number", "a string", "an array", "an object"};
    return (unsigned)k < 6 ? names[k] : "?";
}
