/* blend_scene.c — the blend's inputs from a scene (docs/contract.md §5, §7): what `cumulus inspect` and the
 * per-frame cloud system hand to cu_blend_compute for each cloud of a cu_scene.
 *
 * Kept apart from blend.c so the pure blend has no dependency on the scene loader or the cloud
 * model; this file is the only place that knows where each input comes from.
 */
#include "cloud_blend/blend.h"
#include "cloud_model/cloud_model.h"

cu_blend_input cu_blend_input_for_cloud(const cu_scene *s, int i, cu_v3 eye, cu_v3 look) {
    cu_blend_input in = {0};
    in.eye = eye;
    in.view_dir = cu_v3_sub(look, eye);
    if (!s || i < 0 || i >= s->cloud_count) return in;
    const cu_cloud_desc *c = &s->clouds[i];
    const cu_bake_settings b = cu_scene_cloud_bake(s, i);
    in.center = cu_v3_from(c->position);
    in.radius = cu_cloud_bounding_radius(c);
    in.views = b.views;
    in.view_distance = b.view_distance;
    /* cloud_bake/bake.h: ring observer i stands at world (centre.x + vd·cos φ_i, 0,
     * centre.z + vd·sin φ_i), φ_i = i·360°/n, and the cloud's yaw is applied inside the bake
     * (images in world orientation), so the ring frame is the world frame at ground level 0. */
    in.ring_eye_y = 0.0;
    in.ring_phi0 = 0.0;
    in.blend = s->runtime.blend;
    in.under = s->runtime.under;
    return in;
}
