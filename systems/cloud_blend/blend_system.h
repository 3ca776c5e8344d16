/* blend_system.h — the blend as an ECS feature module (docs/contract.md §5, paper §6.2–6.3).
 *
 * cu_cloud_blend_import registers two components and one system in the CU_ON_BLEND phase:
 *   "cloud_blend_input"  cu_blend_cloud   what a cloud gives the blend (centre, radius, ring);
 *   "cloud_blend"        cu_blend_result  what the blend decided this frame (views, weights,
 *                                         under weight, billboard frame), rewritten every frame;
 * the system runs cu_blend_compute for every entity with both, for the observer stored in the
 * module struct (the app sets `observer` from its camera before cu_world_progress). The result
 * column is written in place without CHANGED events: it changes every frame and its readers
 * (renderer, inspect) read it every frame.
 */
#ifndef CU_BLEND_SYSTEM_H
#define CU_BLEND_SYSTEM_H

#include <stdbool.h>

#include "cloud_blend/blend.h"
#include "ecs/ecs.h"

/* The per-cloud part of cu_blend_input (everything but the observer). */
typedef struct cu_blend_cloud {
    cu_v3 center;
    double radius;
    int views, blend, under;
    double view_distance, ring_eye_y, ring_phi0;
    double bake_elevation; /* cached eb (cu_blend_bake_elevation); 0 = computed each frame */
} cu_blend_cloud;

typedef struct cu_blend_observer {
    cu_v3 eye, view_dir;
} cu_blend_observer;

typedef struct cu_cloud_blend_module {
    cu_component cloud;          /* cu_blend_cloud */
    cu_component blend;          /* cu_blend_result */
    cu_system system;            /* "cloud_blend" in CU_ON_BLEND */
    cu_blend_observer observer;  /* set by the app each frame */
} cu_cloud_blend_module;

/* Register the components and the system into w. `m` is the system's user data: it must outlive
 * the world. Returns false (logged by the ECS) when a registration failed. */
bool cu_cloud_blend_import(cu_world *w, cu_cloud_blend_module *m);
/* The per-cloud input for cloud i of a scene (see cu_blend_input_for_cloud). */
cu_blend_cloud cu_blend_cloud_from_scene(const cu_scene *s, int i);
/* Give entity e both components (its result zeroed until the next progress). */
bool cu_blend_attach(cu_world *w, const cu_cloud_blend_module *m, cu_entity e, const cu_blend_cloud *c);

#endif
