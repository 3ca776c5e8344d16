/* bake_plan.h — baking what a plan keeps (docs/plan.md): the bridge between systems/plan and
 * cu_bake_scene. The bake itself knows nothing of plans; it takes a per-cloud selection
 * (cu_bake_desc.select: products and resolutions), and this file fills it from cu_plan_make.
 *
 * Usage:
 *     cu_bake_report r; cu_plan p;
 *     cu_bake_scene_planned(&(cu_bake_desc){.scene = &s, .out_dir = dir}, &(cu_plan_inputs){0}, &p, &r, &err);
 *     ... cu_plan_free(&p);
 *
 * Compiled into the executable and the tests that link systems/plan (not into cu_cloud_bake, so
 * the bake's own users need no plan).
 */
#ifndef CU_BAKE_PLAN_H
#define CU_BAKE_PLAN_H

#include "cloud_bake/bake.h"
#include "plan/plan.h"

/* A shallow copy of d->scene in which every cloud carries the settings the bake would use for it
 * (cu_bake_settings_for: the desc's overrides applied), so a plan made of it plans exactly what
 * is baked. Shares the ellipsoids; release with cu_bake_resolved_scene_release. */
cu_status cu_bake_resolved_scene(const cu_bake_desc *d, cu_scene *out, cu_error *err);
void cu_bake_resolved_scene_release(cu_scene *out);

/* sel[i] (n entries) from the plan: products (0 for a cloud that is not seen, or shares another
 * cloud's set: source says which), the ring/under resolution and the transmittance map's. */
void cu_bake_select_from_plan(const cu_plan *p, cu_bake_select *sel, int n);

/* Make the plan of d->scene (with d's overrides) with `in` (NULL: defaults) and bake what it
 * keeps. *plan_out (may be NULL) receives the plan (cu_plan_free it). Returns as cu_bake_scene,
 * or the plan's CU_EXIT_INPUT. */
cu_status cu_bake_scene_planned(const cu_bake_desc *d, const cu_plan_inputs *in, cu_plan *plan_out,
                                cu_bake_report *r, cu_error *err);

#endif
