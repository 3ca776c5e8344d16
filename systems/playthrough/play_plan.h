/* play_plan.h — a playthrough script as inputs of the bake plan (docs/plan.md): the camera path the
 * script flies over a scene and what it edits, in the form cu_plan_make takes (systems/plan).
 * One function for `cumulus plan --script`, `cumulus bake --script` and `cumulus play`.
 *
 * Usage:
 *     cu_play_plan_paths buf = {0};
 *     cu_plan_inputs in = {0};
 *     cu_play_plan_inputs(&script, &scene, "flyover.json", &buf, &in, &err);  // fills the script part
 *     ... cu_plan_make(&scene, &in, ...) ...
 *     cu_play_plan_paths_free(&buf);                                          // after the plan is made
 */
#ifndef CU_PLAY_PLAN_H
#define CU_PLAY_PLAN_H

#include "plan/plan.h"
#include "playthrough/script.h"

/* The arrays `in` points into (owned; reused by later calls with the same script). */
typedef struct cu_play_plan_paths {
    double (*eye)[3], (*look)[3];
    int *edited;
} cu_play_plan_paths;

/* Set in's script fields: the camera eye/look of every frame over `scene` (the scene as the script
 * has edited it so far, for `play`), the scene clouds the script moves, edits or removes, whether
 * it edits the sun or the bake settings, and the script's frame size and field of view (a caller
 * with its own --size/--fov overrides them after the call). `name` is kept as in->script_name.
 * Returns 0 or CU_EXIT_IO (out of memory). */
cu_status cu_play_plan_inputs(const cu_play_script *sc, const cu_scene *scene, const char *name, cu_play_plan_paths *buf,
                              cu_plan_inputs *in, cu_error *err);
void cu_play_plan_paths_free(cu_play_plan_paths *buf);

#endif
