/* scene_internal.h — what scene_io.c (loading and saving through engine/doc) and scene_check.c
 * (the rules no single field's range can express) share. Not a public header: nothing outside
 * systems/scene includes it.
 *
 * engine/doc's walker calls three hooks while loading (element defaults, before a field, after a
 * struct) and one while saving (the base a field is diffed against). They are where the scene's
 * inheritance rules live: a cloud's "bake" starts from the scene's, its "phase" from its bake's.
 */
#ifndef CU_SCENE_INTERNAL_H
#define CU_SCENE_INTERNAL_H

#include <stddef.h>

#include "doc/doc.h"
#include "scene/scene.h"

/* scene_check.c: the hooks. */
void cu_scene_element_defaults(const cu_scene *s, const cu_type *t, void *el);
void cu_scene_before_field(const cu_scene *s, const cu_type *t, void *obj, const cu_field *f);
void cu_scene_validate(const cu_doc_check *c, const cu_type *t, void *obj);
const void *cu_scene_field_base(const cu_scene *s, const cu_type *t, const void *obj, const cu_field *f);

/* The camera bounds table (scene_types.c); not in scene.h because only the loader needs it. */
extern const cu_type cu_type_camera_bounds;

/* The embedded default scene (generated at build time from assets/scenes/default.json). */
extern const char cu_scene_default_json[];

#endif
