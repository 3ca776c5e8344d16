/* scene_path.c — file names inside a scene resolve against the scene's folder (docs/scene.md).
 *
 * The rule itself (lexical normalisation, absolute and climbing names refused) is
 * cu_path_resolve in core/util, shared with the other readers of names in files (playthrough and
 * editor scripts, bake manifests); this file only supplies the scene's folder.
 */
#include <stdio.h>
#include <string.h>

#include "core/util.h"
#include "scene/scene_path.h"

void cu_scene_folder(const cu_scene *s, char *out, size_t cap) {
    if (!cap) return;
    const char *p = s ? s->path : "";
    if (!p[0]) snprintf(out, cap, ".");
    else cu_path_folder(p, out, cap);
}

cu_status cu_scene_resolve_path(const cu_scene *s, const char *name, char *out, size_t cap, bool allow_any,
                                cu_error *err) {
    char dir[4096];
    cu_scene_folder(s, dir, sizeof dir);
    return cu_path_resolve(dir, name, "scene", allow_any, out, cap, err);
}
