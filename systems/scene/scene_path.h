/* scene_path.h — resolving file names written inside a scene (docs/scene.md "Paths").
 *
 * A scene may name other files (textures, scripts, caches). They are relative to the scene file's
 * folder, so a scene folder can be moved or shared as a whole, and a scene from elsewhere cannot
 * make the program read or write outside that folder: absolute names and ".." components that
 * climb out of it are refused unless the user asked for it (--allow-any-path). The check is on
 * the name's text (lexical); symbolic links inside the folder are trusted like the folder itself.
 */
#ifndef CU_SCENE_PATH_H
#define CU_SCENE_PATH_H

#include <stdbool.h>
#include <stddef.h>

#include "core/log.h"
#include "scene/scene.h"

/* Resolve `name` (as written in scene s) into out[cap]: the scene's folder joined with the name,
 * "." segments and "a/.." pairs removed. A scene loaded from memory resolves against the current
 * folder. Refused with CU_EXIT_INPUT and a message naming the path: an empty name, a NUL-free
 * name too long for out, and — unless allow_any — absolute names and names that leave the
 * scene's folder. With allow_any an absolute name is returned as given. */
cu_status cu_scene_resolve_path(const cu_scene *s, const char *name, char *out, size_t cap, bool allow_any,
                                cu_error *err);

/* The folder of scene s ("." for a scene not loaded from a file) into out[cap]. */
void cu_scene_folder(const cu_scene *s, char *out, size_t cap);

#endif
