/* bake_plan.c — see bake_plan.h: baking what cu_plan_make keeps (docs/plan.md). */
#include "plan/bake_plan.h"

#include <stdlib.h>
#include <string.h>

cu_status cu_bake_resolved_scene(const cu_bake_desc *d, cu_scene *out, cu_error *err) {
    *out = *d->scene;
    out->clouds = NULL;
    out->cloud_count = 0;
    int n = d->scene->cloud_count;
    if (n <= 0) return 0;
    out->clouds = calloc((size_t)n, sizeof *out->clouds);
    if (!out->clouds) {
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory");
        return CU_EXIT_IO;
    }
    for (int i = 0; i < n; i++) {
        out->clouds[i] = d->scene->clouds[i];
        out->clouds[i].bake = cu_bake_settings_for(d, i);
        out->clouds[i].has_bake = true;
        out->clouds[i].has_phase = false; /* the settings hold the resolved phase */
    }
    out->cloud_count = n;
    return 0;
}

void cu_bake_resolved_scene_release(cu_scene *out) {
    if (!out) return;
    free(out->clouds);
    out->clouds = NULL;
    out->cloud_count = 0;
}

void cu_bake_select_from_plan(const cu_plan *p, cu_bake_select *sel, int n) {
    for (int i = 0; i < n; i++) {
        memset(&sel[i], 0, sizeof sel[i]);
        if (i >= p->cloud_count) continue;
        const cu_plan_cloud *c = &p->clouds[i];
        sel[i].products = cu_plan_products(p, i) & CU_BAKE_ALL;
        sel[i].resolution = c->resolution;
        sel[i].trans_resolution = c->trans_resolution;
        if (c->source >= 0 && c->source < n && c->source != i) {
            sel[i].source = c->source + 1;
            sel[i].ring_phi0 = c->ring_phi0;
        }
    }
}

cu_status cu_bake_scene_planned(const cu_bake_desc *d, const cu_plan_inputs *in, cu_plan *plan_out,
                                cu_bake_report *r, cu_error *err) {
    memset(r, 0, sizeof *r);
    if (plan_out) memset(plan_out, 0, sizeof *plan_out);
    if (!d || !d->scene) {
        cu_error_set(err, CU_EXIT_INPUT, "BAKE: no scene");
        return CU_EXIT_INPUT;
    }
    cu_scene rs;
    cu_status st = cu_bake_resolved_scene(d, &rs, err);
    if (st) return st;
    cu_plan p;
    st = cu_plan_make(&rs, in ? in : &(cu_plan_inputs){0}, &p, err);
    if (st) {
        cu_bake_resolved_scene_release(&rs);
        return st;
    }
    int n = rs.cloud_count;
    cu_bake_select *sel = calloc((size_t)(n > 0 ? n : 1), sizeof *sel);
    if (!sel) {
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory");
        st = CU_EXIT_IO;
    } else {
        cu_bake_select_from_plan(&p, sel, n);
        /* a set shared by clouds with different bake resolutions is cast on the group's largest
         * grid (the plan's settings); for every other cloud this is its own resolution */
        for (int i = 0; i < n; i++)
            if (sel[i].products && p.clouds[i].settings.resolution > 0) rs.clouds[i].bake.resolution = p.clouds[i].settings.resolution;
        cu_bake_desc dd = *d;
        dd.scene = &rs;
        dd.views = dd.resolution = dd.voxels = dd.orders = 0; /* already in rs */
        dd.select = sel;
        st = cu_bake_scene(&dd, r, err);
    }
    free(sel);
    cu_bake_resolved_scene_release(&rs);
    if (plan_out) *plan_out = p;
    else cu_plan_free(&p);
    return st;
}
