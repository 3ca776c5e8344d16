/* blend_system.c — the CU_ON_BLEND system of the cloud blend (see blend_system.h; docs/contract.md §5).
 *
 * Why a column loop over cu_blend_compute: the system must cost no more than the plain batch
 * (≤ 1 ms for 10^4 clouds), so it walks the query's runs and writes results in place; the view
 * direction's elevation is computed once per frame, like cu_blend_compute_batch does.
 */
#include "cloud_blend/blend_system.h"

static void blend_run(cu_iter *it) {
    const cu_cloud_blend_module *m = it->user;
    cu_blend_input in = {0};
    in.eye = m->observer.eye;
    in.view_dir = m->observer.view_dir;
    const double e = cu_blend_view_elevation(in.view_dir);
    while (cu_iter_next(it)) {
        const cu_blend_cloud *c = cu_iter_column(it, 0);
        cu_blend_result *out = cu_iter_column(it, 1);
        for (int i = 0; i < it->count; i++) {
            in.center = c[i].center;
            in.radius = c[i].radius;
            in.views = c[i].views;
            in.blend = c[i].blend;
            in.under = c[i].under;
            in.view_distance = c[i].view_distance;
            in.ring_eye_y = c[i].ring_eye_y;
            in.ring_phi0 = c[i].ring_phi0;
            in.bake_elevation = c[i].bake_elevation;
            cu_blend_compute_with_elevation(&in, e, &out[i]);
        }
    }
}

bool cu_cloud_blend_import(cu_world *w, cu_cloud_blend_module *m) {
    m->cloud = cu_component_register(w, &(cu_component_desc){.name = "cloud_blend_input", .size = sizeof(cu_blend_cloud)});
    m->blend = cu_component_register(w, &(cu_component_desc){.name = "cloud_blend", .size = sizeof(cu_blend_result)});
    if (!m->cloud.id || !m->blend.id) return false;
    m->system = cu_system_register(w, &(cu_system_desc){.name = "cloud_blend",
                                                        .phase = CU_ON_BLEND,
                                                        .query = {.with = {m->cloud, m->blend}},
                                                        .fn = blend_run,
                                                        .user = m,
                                                        .pack = true});
    return m->system.id != 0;
}

cu_blend_cloud cu_blend_cloud_from_scene(const cu_scene *s, int i) {
    cu_blend_input in = cu_blend_input_for_cloud(s, i, cu_v3_make(0, 0, 0), cu_v3_make(1, 0, 0));
    cu_blend_cloud c = {in.center,        in.radius,     in.views,     in.blend, in.under,
                        in.view_distance, in.ring_eye_y, in.ring_phi0, 0.0};
    c.bake_elevation = cu_blend_bake_elevation(in.center.y, in.ring_eye_y, in.view_distance);
    return c;
}

bool cu_blend_attach(cu_world *w, const cu_cloud_blend_module *m, cu_entity e, const cu_blend_cloud *c) {
    return cu_set(w, e, m->cloud, c) && cu_set(w, e, m->blend, NULL);
}
