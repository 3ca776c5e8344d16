/* input_script.c — parses the editor's input-event scripts (input_script.h) through engine/doc's
 * positioned reader, so every error names FILE:LINE:COL of the value it is about. */
#include <ctype.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "doc/doc.h"
#include "editor/input_script.h"

#define SCRIPT_MAX_DEPTH 64 /* JSON nesting a script may use */

int cu_ed_key_from_name(const char *n) {
    if (!n) return -1;
    if (n[0] && !n[1] && isalnum((unsigned char)n[0])) return toupper((unsigned char)n[0]);
    if (n[0] && !n[1] && (n[0] == '[' || n[0] == ']')) return n[0]; /* the time of day */
    static const struct { const char *name; int key; } k[] = {
        {"escape", CU_ED_KEY_ESCAPE}, {"delete", CU_ED_KEY_DELETE}, {"tab", CU_ED_KEY_TAB},
        {"enter", CU_ED_KEY_ENTER},   {"shift", CU_ED_KEY_SHIFT},   {"ctrl", CU_ED_KEY_CTRL},
        {"alt", CU_ED_KEY_ALT},       {"space", CU_ED_KEY_SPACE},
    };
    for (size_t i = 0; i < sizeof k / sizeof k[0]; i++)
        if (!strcmp(n, k[i].name)) return k[i].key;
    return -1;
}

static int parse_mods(const char *s) {
    int m = 0;
    if (!s) return 0;
    if (strstr(s, "shift")) m |= CU_ED_MOD_SHIFT;
    if (strstr(s, "ctrl")) m |= CU_ED_MOD_CTRL;
    if (strstr(s, "alt")) m |= CU_ED_MOD_ALT;
    return m;
}

static bool push(cu_ed_script *s, const cu_ed_script_item *it) {
    cu_ed_script_item *n = realloc(s->items, sizeof *n * (size_t)(s->count + 1));
    if (!n) return false;
    s->items = n;
    s->items[s->count++] = *it;
    if (it->frame > s->last_frame) s->last_frame = it->frame;
    return true;
}

/* Member key of o as a string (NULL when absent or of another kind). */
static const char *str_of(const cu_doc_node *o, const char *key) {
    const cu_doc_node *v = cu_doc_find(o, key);
    return v && v->kind == CU_DOC_STRING ? v->str : NULL;
}

/* Fill err with "FILE:LINE:COL: events[idx]: what" at node n (the event itself when n is NULL). */
static void fail_at(const cu_doc *doc, const cu_doc_node *n, const cu_doc_node *ev, int idx, cu_error *err,
                    const char *fmt, ...) __attribute__((format(printf, 6, 7)));
static void fail_at(const cu_doc *doc, const cu_doc_node *n, const cu_doc_node *ev, int idx, cu_error *err,
                    const char *fmt, ...) {
    char where[600], what[1100];
    cu_doc_where(doc, n ? n : ev, false, where, sizeof where);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: %s", where, idx, what);
}

cu_status cu_ed_script_parse(cu_ed_script *s, const char *text, const char *name, const cu_path_policy *paths,
                             cu_error *err) {
    memset(s, 0, sizeof *s);
    cu_path_policy pp = paths ? *paths : (cu_path_policy){0};
    cu_doc doc;
    cu_doc_problem pe;
    cu_status st = cu_doc_parse(&doc, text, strlen(text), name, SCRIPT_MAX_DEPTH, &pe);
    if (st == CU_EXIT_IO) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", name);
        cu_doc_free(&doc);
        return CU_EXIT_IO;
    }
    const cu_doc_node *evs = st ? NULL : cu_doc_find(doc.root, "events");
    if (!evs || evs->kind != CU_DOC_ARRAY) {
        char where[600];
        if (st) cu_doc_where_off(&doc, pe.off, where, sizeof where);
        else cu_doc_where(&doc, evs ? evs : doc.root, false, where, sizeof where);
        cu_error_set(err, CU_EXIT_INPUT, "%s: not a JSON object with an \"events\" array", where);
        cu_doc_free(&doc);
        return CU_EXIT_INPUT;
    }
    int idx = 0, prev = 0;
    for (const cu_doc_node *e = evs->child; e; e = e->next, idx++) {
        const cu_doc_node *fr = cu_doc_find(e, "frame"), *tn = cu_doc_find(e, "type");
        const char *type = str_of(e, "type");
        cu_ed_script_item it;
        memset(&it, 0, sizeof it);
        if (!fr || fr->kind != CU_DOC_NUMBER || fr->num < 0 || fr->num > 1e7 || !type) {
            fail_at(&doc, NULL, e, idx, err, "needs \"frame\" (>= 0) and \"type\"");
            goto fail;
        }
        it.frame = (int)fr->num;
        if (it.frame < prev) {
            fail_at(&doc, fr, e, idx, err, "frames must not decrease");
            goto fail;
        }
        prev = it.frame;
        const cu_doc_node *x = cu_doc_find(e, "x"), *y = cu_doc_find(e, "y");
        it.ev.x = x && x->kind == CU_DOC_NUMBER ? x->num : 0;
        it.ev.y = y && y->kind == CU_DOC_NUMBER ? y->num : 0;
        it.ev.mods = parse_mods(str_of(e, "mods"));
        const char *b = str_of(e, "button");
        it.ev.button = !b || !strcmp(b, "left") ? 0 : !strcmp(b, "right") ? 1 : !strcmp(b, "middle") ? 2 : -1;
        if (it.ev.button < 0) {
            fail_at(&doc, cu_doc_find(e, "button"), e, idx, err, "button \"%s\" (left, right, middle)", b);
            goto fail;
        }
        const char *kn = str_of(e, "key");
        bool keyed = !strcmp(type, "key") || !strcmp(type, "key_down") || !strcmp(type, "key_up");
        if (keyed && (it.ev.key = cu_ed_key_from_name(kn)) < 0) {
            fail_at(&doc, cu_doc_find(e, "key"), e, idx, err, "unknown key \"%s\"", kn ? kn : "(none)");
            goto fail;
        }
        bool ok = true;
        if (!strcmp(type, "mouse_move")) {
            it.ev.type = CU_ED_MOUSE_MOVE;
            ok = push(s, &it);
        } else if (!strcmp(type, "mouse_down") || !strcmp(type, "mouse_up")) {
            it.ev.type = type[6] == 'd' ? CU_ED_MOUSE_DOWN : CU_ED_MOUSE_UP;
            cu_ed_script_item mv = it;
            mv.ev.type = CU_ED_MOUSE_MOVE; /* the cursor is there first */
            ok = push(s, &mv) && push(s, &it);
        } else if (!strcmp(type, "key")) {
            it.ev.type = CU_ED_KEY_DOWN;
            ok = push(s, &it);
            it.ev.type = CU_ED_KEY_UP;
            ok = ok && push(s, &it);
        } else if (!strcmp(type, "key_down") || !strcmp(type, "key_up")) {
            it.ev.type = type[4] == 'd' ? CU_ED_KEY_DOWN : CU_ED_KEY_UP;
            ok = push(s, &it);
        } else if (!strcmp(type, "scroll")) {
            it.ev.type = CU_ED_SCROLL;
            ok = push(s, &it);
        } else if (!strcmp(type, "wait_bakes")) {
            it.kind = CU_SCRIPT_WAIT_BAKES;
            ok = push(s, &it);
        } else if (!strcmp(type, "screenshot")) {
            const char *f = str_of(e, "file");
            if (!f || !*f) {
                fail_at(&doc, cu_doc_find(e, "file"), e, idx, err, "screenshot needs \"file\"");
                goto fail;
            }
            /* a screenshot is an output, written where the editor runs (the current
             * folder, as --screenshot), and a script may not aim it anywhere else. */
            cu_error pe = {0};
            if (cu_path_resolve_in(pp.assets_dir, NULL, f, "script", !pp.contained, it.file, sizeof it.file, &pe)) {
                fail_at(&doc, cu_doc_find(e, "file"), e, idx, err, "screenshot \"file\": %s", pe.msg);
                goto fail;
            }
            it.kind = CU_SCRIPT_SCREENSHOT;
            ok = push(s, &it);
        } else if (!strcmp(type, "text")) {
            /* typed text: one CU_ED_CHAR per byte (the panel takes ASCII digits and signs) */
            const char *t = str_of(e, "text");
            if (!t || !*t) {
                fail_at(&doc, cu_doc_find(e, "text"), e, idx, err, "text needs \"text\"");
                goto fail;
            }
            it.ev.type = CU_ED_CHAR;
            for (const char *c = t; *c && ok; c++) {
                it.ev.key = (unsigned char)*c;
                ok = push(s, &it);
            }
        } else if (!strcmp(type, "wait_reload")) {
            it.kind = CU_SCRIPT_WAIT_RELOAD;
            ok = push(s, &it);
        } else if (!strcmp(type, "close")) {
            it.ev.type = CU_ED_CLOSE;
            ok = push(s, &it);
        } else {
            fail_at(&doc, tn, e, idx, err, "unknown type \"%s\"", type);
            goto fail;
        }
        if (!ok) {
            cu_error_set(err, CU_EXIT_IO, "%s: out of memory", name);
            goto fail;
        }
    }
    cu_doc_free(&doc);
    return 0;
fail:
    cu_doc_free(&doc);
    cu_ed_script_free(s);
    return err->status;
}

cu_status cu_ed_script_load(cu_ed_script *s, const char *path, const cu_path_policy *paths, cu_error *err) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: cannot open", path);
        return CU_EXIT_INPUT;
    }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    if (n < 0 || n > (16 << 20)) {
        fclose(f);
        cu_error_set(err, CU_EXIT_INPUT, "%s: too large", path);
        return CU_EXIT_INPUT;
    }
    char *t = malloc((size_t)n + 1);
    if (!t || fread(t, 1, (size_t)n, f) != (size_t)n) {
        free(t);
        fclose(f);
        cu_error_set(err, CU_EXIT_IO, "%s: cannot read", path);
        return CU_EXIT_IO;
    }
    fclose(f);
    t[n] = 0;
    cu_status st = cu_ed_script_parse(s, t, path, paths, err);
    free(t);
    return st;
}

void cu_ed_script_free(cu_ed_script *s) {
    free(s->items);
    memset(s, 0, sizeof *s);
}
