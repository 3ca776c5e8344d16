/* input_script.c — parses the editor's input-event scripts (input_script.h) with cJSON. */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "core/util.h"
#include "editor/input_script.h"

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

cu_status cu_ed_script_parse(cu_ed_script *s, const char *text, const char *name, cu_error *err) {
    memset(s, 0, sizeof *s);
    cJSON *root = cJSON_Parse(text);
    cJSON *evs = root ? cJSON_GetObjectItemCaseSensitive(root, "events") : NULL;
    if (!cJSON_IsArray(evs)) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: not a JSON object with an \"events\" array", name);
        cJSON_Delete(root);
        return CU_EXIT_INPUT;
    }
    int idx = 0, prev = 0;
    const cJSON *e;
    cJSON_ArrayForEach(e, evs) {
        const cJSON *fr = cJSON_GetObjectItemCaseSensitive(e, "frame");
        const char *type = cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(e, "type"));
        cu_ed_script_item it;
        memset(&it, 0, sizeof it);
        if (!cJSON_IsNumber(fr) || fr->valuedouble < 0 || fr->valuedouble > 1e7 || !type) {
            cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: needs \"frame\" (>= 0) and \"type\"", name, idx);
            goto fail;
        }
        it.frame = (int)fr->valuedouble;
        if (it.frame < prev) {
            cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: frames must not decrease", name, idx);
            goto fail;
        }
        prev = it.frame;
        const cJSON *x = cJSON_GetObjectItemCaseSensitive(e, "x"), *y = cJSON_GetObjectItemCaseSensitive(e, "y");
        it.ev.x = cJSON_IsNumber(x) ? x->valuedouble : 0;
        it.ev.y = cJSON_IsNumber(y) ? y->valuedouble : 0;
        it.ev.mods = parse_mods(cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(e, "mods")));
        const char *b = cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(e, "button"));
        it.ev.button = !b || !strcmp(b, "left") ? 0 : !strcmp(b, "right") ? 1 : !strcmp(b, "middle") ? 2 : -1;
        if (it.ev.button < 0) {
            cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: button \"%s\" (left, right, middle)", name, idx, b);
            goto fail;
        }
        const char *kn = cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(e, "key"));
        bool keyed = !strcmp(type, "key") || !strcmp(type, "key_down") || !strcmp(type, "key_up");
        if (keyed && (it.ev.key = cu_ed_key_from_name(kn)) < 0) {
            cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: unknown key \"%s\"", name, idx, kn ? kn : "(none)");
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
            const char *f = cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(e, "file"));
            if (!f || !*f) {
                cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: screenshot needs \"file\"", name, idx);
                goto fail;
            }
            /* a screenshot is an output, written where the editor runs (the current
             * folder, as --screenshot), and a script may not aim it anywhere else. */
            cu_error pe = {0};
            if (cu_path_resolve(NULL, f, "script", !cu_paths_contained, it.file, sizeof it.file, &pe)) {
                int line = 0, col = 0;
                if (cu_json_string_pos(text, strlen(text), f, &line, &col))
                    cu_error_set(err, CU_EXIT_INPUT, "%s:%d:%d: events[%d]: screenshot \"file\": %s", name, line, col,
                                 idx, pe.msg);
                else
                    cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: screenshot \"file\": %s", name, idx, pe.msg);
                goto fail;
            }
            it.kind = CU_SCRIPT_SCREENSHOT;
            ok = push(s, &it);
        } else if (!strcmp(type, "text")) {
            /* typed text: one CU_ED_CHAR per byte (the panel takes ASCII digits and signs) */
            const char *t = cJSON_GetStringValue(cJSON_GetObjectItemCaseSensitive(e, "text"));
            if (!t || !*t) {
                cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: text needs \"text\"", name, idx);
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
            cu_error_set(err, CU_EXIT_INPUT, "%s: events[%d]: unknown type \"%s\"", name, idx, type);
            goto fail;
        }
        if (!ok) {
            cu_error_set(err, CU_EXIT_IO, "%s: out of memory", name);
            goto fail;
        }
        idx++;
    }
    cJSON_Delete(root);
    return 0;
fail:
    cJSON_Delete(root);
    cu_ed_script_free(s);
    return err->status;
}

cu_status cu_ed_script_load(cu_ed_script *s, const char *path, cu_error *err) {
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
    cu_status st = cu_ed_script_parse(s, t, path, err);
    free(t);
    return st;
}

void cu_ed_script_free(cu_ed_script *s) {
    free(s->items);
    memset(s, 0, sizeof *s);
}
