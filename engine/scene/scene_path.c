/* scene_path.c — file names inside a scene resolve against the scene's folder (issue 13).
 *
 * Why lexical: the check must hold before the file exists (a bake writes new files), and it must
 * not depend on the current folder. Segments are normalised on the name alone ("a/./b/../c" is
 * "a/c"); a ".." with nothing left to pop would climb out of the folder and is refused.
 */
#include <stdio.h>
#include <string.h>

#include "scene/scene_path.h"

void cu_scene_folder(const cu_scene *s, char *out, size_t cap) {
    if (!cap) return;
    const char *p = s ? s->path : "";
    const char *slash = strrchr(p, '/');
    if (!p[0] || !slash) {
        snprintf(out, cap, ".");
    } else if (slash == p) {
        snprintf(out, cap, "/");
    } else {
        snprintf(out, cap, "%.*s", (int)(slash - p), p);
    }
}

cu_status cu_scene_resolve_path(const cu_scene *s, const char *name, char *out, size_t cap, bool allow_any,
                                cu_error *err) {
    if (cap) out[0] = 0;
    if (!name || !name[0]) {
        cu_error_set(err, CU_EXIT_INPUT, "path: empty file name");
        return CU_EXIT_INPUT;
    }
    bool absolute = name[0] == '/';
    if (absolute && !allow_any) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: absolute paths are refused in a scene (use --allow-any-path)", name);
        return CU_EXIT_INPUT;
    }
    /* Normalise into norm: keep (start, length) of each kept segment. */
    size_t nlen = strlen(name);
    char norm[4096];
    if (nlen >= sizeof norm) {
        cu_error_set(err, CU_EXIT_INPUT, "%.64s...: path longer than %zu bytes", name, sizeof norm - 1);
        return CU_EXIT_INPUT;
    }
    size_t len = 0;
    int depth = 0, ups = 0; /* kept real segments, leading ".." kept (allow_any only) */
    const char *p = name;
    while (*p) {
        while (*p == '/') p++;
        if (!*p) break;
        const char *q = p;
        while (*q && *q != '/') q++;
        size_t sl = (size_t)(q - p);
        if (sl == 1 && p[0] == '.') {
            /* skip */
        } else if (sl == 2 && p[0] == '.' && p[1] == '.') {
            if (depth > 0) {
                /* pop the last segment */
                while (len > 0 && norm[len - 1] != '/') len--;
                if (len > 0) len--;
                depth--;
            } else if (absolute) {
                /* "/.." is "/" */
            } else if (!allow_any) {
                cu_error_set(err, CU_EXIT_INPUT,
                             "%s: path leaves the scene's folder (use --allow-any-path)", name);
                return CU_EXIT_INPUT;
            } else {
                if (len) norm[len++] = '/';
                memcpy(norm + len, "..", 2);
                len += 2;
                ups++;
            }
        } else {
            if (len) norm[len++] = '/';
            memcpy(norm + len, p, sl);
            len += sl;
            depth++;
        }
        p = q;
    }
    norm[len] = 0;
    if (depth == 0 && ups == 0) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: names a folder, not a file", name);
        return CU_EXIT_INPUT;
    }
    int n;
    if (absolute) {
        n = snprintf(out, cap, "/%s", norm);
    } else {
        char dir[4096];
        cu_scene_folder(s, dir, sizeof dir);
        if (!strcmp(dir, "."))
            n = snprintf(out, cap, "%s", norm);
        else if (!strcmp(dir, "/"))
            n = snprintf(out, cap, "/%s", norm);
        else
            n = snprintf(out, cap, "%s/%s", dir, norm);
    }
    if (n < 0 || (size_t)n >= cap) {
        if (cap) out[0] = 0;
        cu_error_set(err, CU_EXIT_INPUT, "%s: resolved path does not fit in %zu bytes", name, cap);
        return CU_EXIT_INPUT;
    }
    return 0;
}
