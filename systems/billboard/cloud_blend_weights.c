/* cloud_blend_weights.c — the blend system "cloud_blend_weights" (phase CU_ON_BLEND): per cloud
 * entity, the triple-layer blend (paper §6.3) and the billboard's placement for this frame's
 * observer, with view-cone culling when the view is known (cu_clouds_set_view).
 *
 * The formulas of the blend are not repeated here: the system hands every cloud to
 * cu_blend_compute_with_elevation (systems/cloud_blend/blend.h) and copies what it decided into
 * the Blend and Billboard components.
 */
#include <math.h>

#include "billboard/billboard_internal.h"

void cu_clouds_weights_run(cu_iter *it) {
    cu_clouds *m = it->user;
    cu_blend_input in = {0};
    in.eye = m->eye;
    in.view_dir = cu_v3_sub(m->look, m->eye);
    in.blend = m->scene->runtime.blend;
    in.under = m->scene->runtime.under;
    const double e = cu_blend_view_elevation(in.view_dir);
    const bool cull = m->cull;
    const cu_v3 fwd = cu_v3_norm(in.view_dir);
    const double ca = m->cone_cos, sa = m->cone_sin;
    cu_blend_result r;
    while (cu_iter_next(it)) {
        const cu_cloud_c *c = cu_iter_column(it, 0);
        cu_blend_c *b = cu_iter_column(it, 1);
        cu_billboard_c *q = cu_iter_column(it, 2);
        for (int i = 0; i < it->count; i++) {
            if (cull) {
                /* outside when the angle to the centre exceeds the cone's half-angle plus the
                 * sphere's angular radius: cos θ < cos(α + β) */
                double dx = c[i].center[0] - in.eye.x, dy = c[i].center[1] - in.eye.y, dz = c[i].center[2] - in.eye.z;
                double dist = sqrt(dx * dx + dy * dy + dz * dz), rad = c[i].radius;
                if (dist > rad) {
                    double sb = rad / dist, cb = sqrt(1 - sb * sb);
                    if (dx * fwd.x + dy * fwd.y + dz * fwd.z < dist * (ca * cb - sa * sb)) {
                        b[i].visible = 0;
                        continue;
                    }
                }
            }
            b[i].visible = 1;
            in.center = cu_v3_from(c[i].center);
            in.radius = c[i].radius;
            in.views = c[i].views;
            in.view_distance = c[i].view_distance;
            in.bake_elevation = c[i].bake_elevation;
            cu_blend_compute_with_elevation(&in, e, &r);
            for (int k = 0; k < 3; k++) {
                b[i].view[k] = r.view[k];
                b[i].weight[k] = r.weight[k];
            }
            b[i].under_weight = r.under_weight;
            b[i].phi = r.phi;
            b[i].r = r.r;
            b[i].a = r.a;
            b[i].e = r.e;
            q[i].center[0] = c[i].center[0];
            q[i].center[1] = c[i].center[1];
            q[i].center[2] = c[i].center[2];
            q[i].half_size = r.half_size;
            q[i].yaw = r.yaw;
            q[i].tilt = r.tilt;
        }
    }
}
