/* scene_internal.h — what scene_io.c (the generic JSON walker) and scene_check.c (the rules no
 * single field's range can express) share. Not a public header: nothing outside systems/scene
 * includes it.
 *
 * The walker calls three hooks while loading (element defaults, before a field, after a struct)
 * and one while saving (the base a field is diffed against). They are where the scene's
 * inheritance rules live: a cloud's "bake" starts from the scene's, its "phase" from its bake's.
 */
#ifndef CU_SCENE_INTERNAL_H
#define CU_SCENE_INTERNAL_H

#include <stddef.h>

#include "scene/scene.h"

struct loader;

/* Where a struct being validated came from: its JSON object, for positions in messages. */
typedef struct cu_scene_check_ctx {
    struct loader *loader;
    const void *node; /* the cJSON object */
} cu_scene_check_ctx;

/* scene_io.c: helpers the checks use (nodes are opaque cJSON pointers). */
const void *cu_scene_check_child(const cu_scene_check_ctx *c, const char *key);
const void *cu_scene_check_element(const void *array_node, int i);
/* Fail at `node` (NULL: the object itself); `key` is appended to the key path when not NULL. */
void cu_scene_check_fail(const cu_scene_check_ctx *c, const void *node, const char *key, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
void cu_scene_line_col(const char *text, size_t len, size_t off, int *line, int *col);
size_t cu_scene_depth_check(const char *t, size_t len, int max_depth);
void cu_scene_format_double(char *buf, size_t cap, double v);

/* scene_check.c: the hooks. */
void cu_scene_element_defaults(const cu_scene *s, const cu_type *t, void *el);
void cu_scene_before_field(const cu_scene *s, const cu_type *t, void *obj, const cu_field *f);
void cu_scene_validate(const cu_scene_check_ctx *c, const cu_type *t, void *obj);
const void *cu_scene_field_base(const cu_scene *s, const cu_type *t, const void *obj, const cu_field *f);

/* The camera bounds table (scene_types.c); not in scene.h because only the loader needs it. */
extern const cu_type cu_type_camera_bounds;

/* The embedded default scene (generated at build time from assets/scenes/default.json). */
extern const char cu_scene_default_json[];

#endif
