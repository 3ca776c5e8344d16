/* test_runtime.c — cloud entities at run time without a GPU (docs/contract.md §5, paper §6.2–6.4):
 * components and systems of cu_clouds_import, bakes through engine/jobs (front views first),
 * the blend the systems store against cu_blend_compute, finite state for edge observers, the
 * quads handed to the renderer, shadows against the maps sampled here independently, and the
 * manifest path. Clouds are tiny (few voxels, small images) so each case bakes in well under a
 * second.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/cloud_runtime.h"
#include "cloud_bake/bake.h"
#include "jobs/jobs.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"terrain\": {\"seed\": 3, \"size\": 8000, \"resolution\": 65, \"height\": 300},"
    " \"shadows\": \"%s\","
    " \"bake\": {\"views\": 8, \"resolution\": 24, \"voxels\": 20, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [200, 1500, -100], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]},"
    "  {\"name\": \"b\", \"position\": [-900, 1300, 700], \"extinction\": 0.02, \"yaw\": 30,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [300, 200, 250], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

static bool load_scene(cu_scene *s, const char *shadows) {
    char text[4096];
    snprintf(text, sizeof text, k_scene, shadows);
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(s, text, strlen(text), "test", &err);
    CHECK_MSG(st == 0, "scene: %s", err.msg);
    return st == 0;
}

typedef struct fixture {
    cu_scene scene;
    cu_world *w;
    cu_clouds *m;
} fixture;

static bool fx_begin(fixture *f, const char *shadows, const cu_clouds_desc *extra) {
    memset(f, 0, sizeof *f);
    if (!load_scene(&f->scene, shadows)) return false;
    f->w = cu_world_make(NULL);
    cu_clouds_desc d = extra ? *extra : (cu_clouds_desc){0};
    d.scene = &f->scene;
    d.keep_images = true;
    f->m = cu_clouds_import(f->w, &d);
    CHECK(f->m != NULL);
    return f->m != NULL;
}

static void fx_end(fixture *f) {
    cu_clouds_destroy(f->m);
    cu_world_destroy(f->w);
    cu_scene_free(&f->scene);
}

static bool finite_blend(const cu_blend_c *b, const cu_billboard_c *q) {
    bool ok = isfinite(b->under_weight) && isfinite(b->phi) && isfinite(b->r) && isfinite(b->a) && isfinite(b->e) &&
              isfinite(q->yaw) && isfinite(q->tilt) && isfinite(q->half_size);
    double sum = b->under_weight;
    for (int k = 0; k < 3; k++) {
        ok &= isfinite(b->weight[k]) && b->view[k] >= 0 && b->view[k] < 8;
        sum += b->weight[k];
    }
    return ok && fabs(sum - 1) < 1e-9 && q->tilt >= 0 && q->tilt <= 90;
}

TEST(runtime, components_and_systems_registered) {
    fixture f;
    if (!fx_begin(&f, "physical", &(cu_clouds_desc){.no_bake = true})) return;
    CHECK_EQ_INT(cu_clouds_spawn(f.m), 2);
    cu_clouds_components c = cu_clouds_query_components(f.m);
    const char *names[] = {"Cloud", "Billboard", "CloudViews", "Blend", "ShadowCaster"};
    cu_component ids[] = {c.cloud, c.billboard, c.views, c.blend, c.shadow};
    for (int k = 0; k < 5; k++) {
        CHECK_EQ_INT(cu_component_lookup(f.w, names[k]).id, ids[k].id);
        CHECK(cu_component_type(f.w, ids[k]) != NULL);
        CHECK_EQ_INT(cu_component_count(f.w, ids[k]), 2);
    }
    CHECK(cu_system_lookup(f.w, "cloud_bake_dispatch").id == c.dispatch.id);
    CHECK(cu_system_lookup(f.w, "cloud_blend_weights").id == c.weights.id);
    CHECK(cu_system_lookup(f.w, "cloud_shadow").id == c.shadow_system.id && c.shadow_system.id != 0);
    /* nothing baked: pending, not drawn */
    cu_clouds_set_observer(f.m, cu_v3_make(-3000, 50, 0), cu_v3_make(0, 1500, 0));
    cu_world_progress(f.w, 0.016);
    const cu_cloud_quad *q;
    CHECK_EQ_INT(cu_clouds_quads(f.m, &q), 0);
    CHECK_EQ_INT(cu_clouds_incomplete(f.m), 2);
    fx_end(&f);
}

TEST(runtime, shadows_off_registers_nothing) {
    fixture f;
    if (!fx_begin(&f, "off", &(cu_clouds_desc){.no_bake = true})) return;
    cu_clouds_spawn(f.m);
    cu_clouds_components c = cu_clouds_query_components(f.m);
    CHECK_EQ_INT(c.shadow.id, 0);
    CHECK_EQ_INT(c.shadow_system.id, 0);
    CHECK_EQ_INT(cu_component_lookup(f.w, "ShadowCaster").id, 0);
    CHECK_EQ_INT(cu_system_lookup(f.w, "cloud_shadow").id, 0);
    cu_world_progress(f.w, 0.016);
    CHECK_EQ_INT(cu_clouds_query_shadow(f.m).texture, 0);
    CHECK(cu_clouds_query_shadow(f.m).lit == NULL);
    CHECK(cu_clouds_shadow_at(f.m, cu_v3_make(200, 0, -100)) == 1.0);
    fx_end(&f);
}

/* Stored Blend/Billboard equal cu_blend_compute for the same observer, for many observers,
 * including the edge cases (r = 0 under the centre, on a TEB, inside, at the centre). */
TEST(runtime, blend_state_matches_blend_compute) {
    fixture f;
    if (!fx_begin(&f, "physical", &(cu_clouds_desc){.no_bake = true})) return;
    cu_clouds_spawn(f.m);
    cu_clouds_components c = cu_clouds_query_components(f.m);
    const double d = 360.0 / 8;
    cu_v3 C = cu_v3_make(200, 1500, -100);
    cu_v3 eyes[64];
    int ne = 0;
    eyes[ne++] = cu_v3_make(200, 0, -100);           /* under the centre, r = 0 */
    eyes[ne++] = C;                                  /* at the centre */
    eyes[ne++] = cu_v3_make(250, 1520, -80);         /* inside */
    for (int k = 0; k < 8; k++) {                    /* on every TEB and every baked position */
        double a = (k * d + d / 2) * CU_DEG, b = k * d * CU_DEG;
        eyes[ne++] = cu_v3_make(C.x + 3000 * cos(a), 0, C.z + 3000 * sin(a));
        eyes[ne++] = cu_v3_make(C.x + 3000 * cos(b), 0, C.z + 3000 * sin(b));
    }
    unsigned s = 12345;
    while (ne < 64) {
        s = s * 1103515245u + 12345u;
        double ang = (s >> 8) % 36000 / 100.0 * CU_DEG;
        s = s * 1103515245u + 12345u;
        double r = (s >> 8) % 5000, y = (s >> 3) % 3000;
        eyes[ne++] = cu_v3_make(C.x + r * cos(ang), y, C.z + r * sin(ang));
    }
    for (int k = 0; k < ne; k++) {
        cu_v3 look = k == 1 ? cu_v3_make(C.x + 1, C.y, C.z) : C;
        cu_clouds_set_observer(f.m, eyes[k], look);
        cu_world_progress(f.w, 0.016);
        cu_iter it = cu_query_iter(f.w, &(cu_query_desc){.with = {c.cloud, c.blend, c.billboard}});
        while (cu_iter_next(&it)) {
            const cu_cloud_c *cl = cu_iter_column(&it, 0);
            const cu_blend_c *b = cu_iter_column(&it, 1);
            const cu_billboard_c *q = cu_iter_column(&it, 2);
            for (int i = 0; i < it.count; i++) {
                cu_blend_input in = cu_blend_input_for_cloud(&f.scene, cl[i].scene_index, eyes[k], look);
                cu_blend_result r;
                cu_blend_compute(&in, &r);
                CHECK_MSG(finite_blend(&b[i], &q[i]), "observer %d cloud %d: non-finite or bad weights", k, i);
                for (int j = 0; j < 3; j++) {
                    CHECK_EQ_INT(b[i].view[j], r.view[j]);
                    CHECK_NEAR(b[i].weight[j], r.weight[j], 1e-12);
                }
                CHECK_NEAR(b[i].under_weight, r.under_weight, 1e-12);
                CHECK_NEAR(q[i].yaw, r.yaw, 1e-12);
                CHECK_NEAR(q[i].tilt, r.tilt, 1e-12);
                CHECK_NEAR(q[i].half_size, fmax(r.half_size, 1.0), 1e-9);
            }
        }
    }
    fx_end(&f);
}

static int ready_ring(const cu_image *const *imgs, int n) {
    int k = 0;
    for (int i = 0; i < n; i++) k += imgs[i] != NULL;
    return k;
}

/* The first ring view that arrives is the observer's front view, the next two its neighbours. */
TEST(runtime, bakes_front_and_neighbours_first) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1})) { CHECK(0); return; }
    fixture f;
    if (!fx_begin(&f, "physical", &(cu_clouds_desc){.inflight_per_cloud = 1})) { cu_jobs_shutdown(); return; }
    cu_entity e = cu_clouds_spawn_one(f.m, 0, NULL);
    CHECK(e.id != 0);
    /* observer at φ = 100°: d = 45°, front 2 (90°), near 3? no: a = +10° → near 3, far 1 */
    cu_v3 C = cu_v3_make(200, 1500, -100);
    cu_v3 eye = cu_v3_make(C.x + 3000 * cos(100 * CU_DEG), 0, C.z + 3000 * sin(100 * CU_DEG));
    cu_clouds_set_observer(f.m, eye, C);
    int order[8], got = 0;
    for (int guard = 0; guard < 20000 && got < 3; guard++) {
        cu_world_progress(f.w, 0.016);
        cu_jobs_flush(0.01);
        for (int k = 0; k < 8; k++) {
            bool seen = false;
            for (int j = 0; j < got; j++) seen |= order[j] == k;
            if (!seen && cu_clouds_view_image(f.m, e, k) && got < 3) order[got++] = k;
        }
    }
    CHECK_EQ_INT(got, 3);
    if (got == 3) {
        CHECK_EQ_INT(order[0], 2);
        CHECK((order[1] == 3 && order[2] == 1) || (order[1] == 1 && order[2] == 3));
    }
    /* preview while the rest bakes, then full */
    const cu_cloud_views_c *v = cu_get(f.w, e, cu_clouds_query_components(f.m).views);
    CHECK(v && (v->state == CU_VIEWS_PREVIEW || v->state == CU_VIEWS_FULL));
    CHECK(cu_clouds_bake_all(f.m, f.w, 120));
    v = cu_get(f.w, e, cu_clouds_query_components(f.m).views);
    CHECK(v && v->state == CU_VIEWS_FULL && v->ready == 8 && v->total == 8);
    const cu_image *imgs[8];
    for (int k = 0; k < 8; k++) imgs[k] = cu_clouds_view_image(f.m, e, k);
    CHECK_EQ_INT(ready_ring(imgs, 8), 8);
    CHECK(cu_clouds_view_image(f.m, e, 8) != NULL);  /* under */
    CHECK(cu_clouds_view_image(f.m, e, 9) != NULL);  /* transmittance */
    fx_end(&f);
    cu_jobs_shutdown();
}

/* After the prepare step, what the current frame draws comes first (edit → on-screen
 * full resolution): the ring views the entity's Blend gives weight > 0 (front, near, far), the under
 * view when its weight is > 0, then the transmittance map (physical shadows on a terrain: the
 * ground shadow is on screen); only then the rest. One worker, one job in flight, so the order of
 * arrival is the order of submission. */
TEST(runtime, bakes_what_the_blend_draws_first) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1})) { CHECK(0); return; }
    fixture f;
    if (!fx_begin(&f, "physical", &(cu_clouds_desc){.inflight_per_cloud = 1})) { cu_jobs_shutdown(); return; }
    cu_entity e = cu_clouds_spawn_one(f.m, 0, NULL);
    /* from below, on baked direction 2 (φ = 90°): the blend draws view 2 alone (near and far get
     * no weight) and the under view; the angular order would bake 3 and 1 next */
    cu_v3 C = cu_v3_make(200, 1500, -100);
    cu_v3 eye = cu_v3_make(C.x, 0, C.z + 2000);
    cu_clouds_set_observer(f.m, eye, C);
    cu_world_progress(f.w, 0.016); /* the prepare job is queued, the Blend computed */
    const cu_blend_c *b = cu_get(f.w, e, cu_clouds_query_components(f.m).blend);
    CHECK(b != NULL);
    if (!b) { fx_end(&f); cu_jobs_shutdown(); return; }
    int want[6], nw = 0;
    for (int k = 0; k < 3; k++) {
        bool dup = false;
        for (int j = 0; j < nw; j++) dup |= want[j] == b->view[k];
        if (b->weight[k] > 0 && !dup) want[nw++] = b->view[k];
    }
    if (b->under_weight > 0) want[nw++] = 8;
    want[nw++] = 9; /* shadows physical over a terrain */
    printf("blend: views %d %d %d weights %.3f %.3f %.3f under %.3f\n", b->view[0], b->view[1], b->view[2], b->weight[0], b->weight[1], b->weight[2], b->under_weight);
    CHECK_MSG(nw >= 2, "blend draws %d views (weights %.3f %.3f %.3f, under %.3f)", nw, b->weight[0], b->weight[1],
              b->weight[2], b->under_weight);
    int order[10], got = 0;
    for (int guard = 0; guard < 20000 && got < 10; guard++) {
        cu_world_progress(f.w, 0.016);
        cu_jobs_flush(0.01);
        for (int k = 0; k < 10; k++) {
            bool seen = false;
            for (int j = 0; j < got; j++) seen |= order[j] == k;
            if (!seen && cu_clouds_view_image(f.m, e, k)) order[got++] = k;
        }
    }
    CHECK_EQ_INT(got, 10);
    for (int j = 0; j < nw && j < got; j++) CHECK_MSG(order[j] == want[j], "arrival %d: slot %d, want %d", j, order[j], want[j]);
    fx_end(&f);
    cu_jobs_shutdown();
}

/* The baked images equal what cloud_bake renders for the same view (same inputs, same code). */
TEST(runtime, job_bake_equals_bake_scene) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    fixture f;
    if (!fx_begin(&f, "physical", NULL)) { cu_jobs_shutdown(); return; }
    cu_clouds_spawn(f.m);
    CHECK(cu_clouds_bake_all(f.m, f.w, 120));
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/runtime_bake", cu_test_tmpdir());
    cu_bake_report rep;
    cu_error err = {0};
    cu_status st = cu_bake_scene(&(cu_bake_desc){.scene = &f.scene, .out_dir = dir, .threads = 2}, &rep, &err);
    CHECK_MSG(st == 0, "bake: %s", err.msg);
    /* a second module fills its cache from the manifest, without baking */
    cu_world *w2 = cu_world_make(NULL);
    cu_clouds *m2 = cu_clouds_import(w2, &(cu_clouds_desc){.scene = &f.scene, .no_bake = true, .keep_images = true});
    cu_clouds_spawn(m2);
    int loaded = 0;
    st = cu_clouds_load_manifest(m2, dir, &loaded, &err);
    CHECK_MSG(st == 0, "manifest: %s", err.msg);
    CHECK_EQ_INT(loaded, 2);
    cu_world_progress(w2, 0);
    CHECK_EQ_INT(cu_clouds_incomplete(m2), 0);
    cu_clouds_components c1 = cu_clouds_query_components(f.m), c2 = cu_clouds_query_components(m2);
    cu_iter a = cu_query_iter(f.w, &(cu_query_desc){.with = {c1.cloud}});
    cu_iter b = cu_query_iter(w2, &(cu_query_desc){.with = {c2.cloud}});
    double worst = 0;
    int compared = 0;
    while (cu_iter_next(&a) && cu_iter_next(&b)) {
        for (int i = 0; i < a.count && i < b.count; i++)
            for (int k = 0; k < 10; k++) {
                const cu_image *x = cu_clouds_view_image(f.m, a.entities[i], k);
                const cu_image *y = cu_clouds_view_image(m2, b.entities[i], k);
                CHECK(x && y);
                if (!x || !y || x->width != y->width) continue;
                /* the files are 8-bit straight sRGB: compare both in that encoding */
                size_t nb = (size_t)x->width * (size_t)x->height * 4;
                uint8_t *bx = malloc(nb), *by = malloc(nb);
                if (bx && by) {
                    cu_image_to_rgba8(x, bx);
                    cu_image_to_rgba8(y, by);
                    for (size_t p = 0; p < nb; p++) {
                        if (bx[p | 3] == 0 && by[p | 3] == 0) continue; /* colour of a transparent texel is undefined */
                        if (abs((int)bx[p] - (int)by[p]) > worst) {
                            worst = abs((int)bx[p] - (int)by[p]);
                            if (worst > 1) printf("cloud %d slot %d byte %zu: %d vs %d (alpha %d %d)\n", i, k, p, bx[p], by[p], bx[p | 3], by[p | 3]);
                        }
                    }
                }
                free(bx);
                free(by);
                compared++;
            }
    }
    CHECK_EQ_INT(compared, 20);
    CHECK_MSG(worst <= 1, "job bake vs cumulus bake: worst %.0f/255", worst);
    printf("job bake vs cumulus bake files: worst %.0f/255 over %d images\n", worst, compared);
    cu_clouds_destroy(m2);
    cu_world_destroy(w2);
    fx_end(&f);
    cu_jobs_shutdown();
}

/* Bilinear sample of channel 0 at (u, v) ∈ [0,1]², computed here independently. */
static double bilinear(const cu_image *img, double u, double v, int ch) {
    double x = u * img->width - 0.5, y = v * img->height - 0.5;
    if (x < 0) x = 0;
    if (y < 0) y = 0;
    if (x > img->width - 1) x = img->width - 1;
    if (y > img->height - 1) y = img->height - 1;
    int x0 = (int)floor(x), y0 = (int)floor(y);
    int x1 = x0 + 1 < img->width ? x0 + 1 : x0, y1 = y0 + 1 < img->height ? y0 + 1 : y0;
    double fx = x - x0, fy = y - y0;
#define PX(xx, yy) img->rgba[4 * ((size_t)(yy) * (size_t)img->width + (size_t)(xx)) + (size_t)ch]
    return (PX(x0, y0) * (1 - fx) + PX(x1, y0) * fx) * (1 - fy) + (PX(x0, y1) * (1 - fx) + PX(x1, y1) * fx) * fy;
#undef PX
}

TEST(runtime, shadow_physical_is_the_map_transmittance) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    fixture f;
    if (!fx_begin(&f, "physical", NULL)) { cu_jobs_shutdown(); return; }
    cu_entity e = cu_clouds_spawn_one(f.m, 0, NULL);
    CHECK(cu_clouds_bake_all(f.m, f.w, 120));
    const cu_image *t = cu_clouds_view_image(f.m, e, 9);
    CHECK(t != NULL);
    if (!t) goto out;
    /* the map's placement as the manifest states it (uv_from_world) */
    cu_bake_shadow_map sm;
    const cu_cloud_desc *cd = &f.scene.clouds[0];
    double R = fmax(cu_cloud_bounding_radius(cd), 1.0);
    cu_bake_shadow_map_place(cd, R, cu_v3_norm(cu_v3_from(f.scene.sun.direction)), t->width, &sm);
    cu_v3 L = cu_v3_norm(cu_v3_from(f.scene.sun.direction));
    int darker = 0;
    double worst = 0;
    for (int k = 0; k < 200; k++) {
        /* ground points whose sun ray passes near the centre */
        double ox = ((k * 37) % 41 - 20) * 25.0, oz = ((k * 53) % 43 - 21) * 25.0;
        double x0 = cd->position[0] - L.x / L.y * cd->position[1] + ox, z0 = cd->position[2] - L.z / L.y * cd->position[1] + oz;
        cu_v3 p = cu_v3_make(x0, cu_clouds_ground_height(f.m, x0, z0), z0);
        double u = cu_v3_dot(sm.right, p) / sm.size + 0.5 - cu_v3_dot(sm.center, sm.right) / sm.size;
        double v = -cu_v3_dot(sm.up, p) / sm.size + 0.5 + cu_v3_dot(sm.center, sm.up) / sm.size;
        double want = (u >= 0 && u <= 1 && v >= 0 && v <= 1) ? bilinear(t, u, v, 1) : 1.0;
        double got = cu_clouds_shadow_at(f.m, p);
        worst = fmax(worst, fabs(got - want));
        darker += want < 0.9;
    }
    CHECK_MSG(worst < 1e-6, "shadow vs map: worst %.3g", worst);
    CHECK_MSG(darker > 20, "only %d of 200 points are under the cloud", darker);
    /* overlapping shadows multiply: a second caster of the same cloud at the same place */
    cu_v3 p0 = cu_v3_make(cd->position[0] - L.x / L.y * cd->position[1], 0, cd->position[2] - L.z / L.y * cd->position[1]);
    p0.y = cu_clouds_ground_height(f.m, p0.x, p0.z);
    double one = cu_clouds_shadow_at(f.m, p0);
    CHECK(one < 0.95);
    cu_clouds_spawn_one(f.m, 0, NULL);
    cu_world_progress(f.w, 0);
    CHECK_NEAR(cu_clouds_shadow_at(f.m, p0), one * one, 1e-9);
    cu_clouds_shadow_finish(f.m); /* the ground map is rebuilt over frames (docs/time_of_day.md §8) */
    /* the ground map holds the same function at its texel centres */
    cu_clouds_shadow_map gm = cu_clouds_query_shadow(f.m);
    CHECK(gm.lit != NULL && gm.width > 2 && gm.height > 2);
    if (gm.lit) {
        double tx = gm.extent[0] / gm.width, tz = gm.extent[1] / gm.height, wmap = 0;
        int n = 0;
        for (int j = 0; j < gm.height; j += 7)
            for (int i = 0; i < gm.width; i += 7) {
                double x = gm.origin[0] + (i + 0.5) * tx, z = gm.origin[1] + (j + 0.5) * tz;
                cu_v3 p = cu_v3_make(x, cu_clouds_ground_height(f.m, x, z), z);
                wmap = fmax(wmap, fabs(gm.lit[(size_t)j * (size_t)gm.width + (size_t)i] - cu_clouds_shadow_at(f.m, p)));
                n++;
            }
        CHECK_MSG(wmap < 1e-5, "ground map vs shadow_at: worst %.3g over %d texels", wmap, n);
    }
out:
    fx_end(&f);
    cu_jobs_shutdown();
}

TEST(runtime, shadow_paper_is_inverted_under_view) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    fixture f;
    if (!fx_begin(&f, "paper", NULL)) { cu_jobs_shutdown(); return; }
    cu_entity e = cu_clouds_spawn_one(f.m, 0, NULL);
    CHECK(cu_clouds_bake_all(f.m, f.w, 120));
    const cu_image *u = cu_clouds_view_image(f.m, e, 8);
    CHECK(u != NULL);
    if (u) {
        const cu_cloud_desc *cd = &f.scene.clouds[0];
        double R = fmax(cu_cloud_bounding_radius(cd), 1.0), worst = 0;
        int darker = 0;
        for (int k = 0; k < 100; k++) {
            double x = cd->position[0] + ((k * 37) % 41 - 20) * 0.05 * R, z = cd->position[2] + ((k * 53) % 43 - 21) * 0.05 * R;
            cu_v3 p = cu_v3_make(x, 10, z);
            double uu = (x - cd->position[0]) / (2 * R) + 0.5, vv = 0.5 - (z - cd->position[2]) / (2 * R);
            double lum = 0.2126 * bilinear(u, uu, vv, 0) + 0.7152 * bilinear(u, uu, vv, 1) + 0.0722 * bilinear(u, uu, vv, 2);
            double want = fmin(1, fmax(0, 1 - lum));
            worst = fmax(worst, fabs(cu_clouds_shadow_at(f.m, p) - want));
            darker += want < 0.95;
        }
        CHECK_MSG(worst < 1e-6, "paper shadow: worst %.3g", worst);
        CHECK(darker > 10);
        /* far from the cloud: lit */
        CHECK(cu_clouds_shadow_at(f.m, cu_v3_make(cd->position[0] + 3 * R, 0, cd->position[2])) == 1.0);
    }
    fx_end(&f);
    cu_jobs_shutdown();
}

/* The quads: one per baked cloud, back to front, weights of each summing to 1. */
TEST(runtime, quads_back_to_front_convex) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    fixture f;
    if (!fx_begin(&f, "physical", NULL)) { cu_jobs_shutdown(); return; }
    cu_clouds_spawn(f.m);
    CHECK(cu_clouds_bake_all(f.m, f.w, 120));
    cu_v3 eyes[] = {{-3000, 50, 0}, {3000, 800, 2000}, {200, 0, -100}, {-900, 1300, 700}};
    for (int k = 0; k < 4; k++) {
        cu_clouds_set_observer(f.m, eyes[k], cu_v3_make(0, 1500, 0));
        cu_world_progress(f.w, 0.016);
        const cu_cloud_quad *q;
        int n = cu_clouds_quads(f.m, &q);
        CHECK_EQ_INT(n, 2);
        double prev = 1e300;
        for (int i = 0; i < n; i++) {
            double dx = q[i].center[0] - eyes[k].x, dy = q[i].center[1] - eyes[k].y, dz = q[i].center[2] - eyes[k].z;
            double d2 = dx * dx + dy * dy + dz * dz, sum = 0;
            CHECK(d2 <= prev * (1 + 1e-6));
            prev = d2;
            for (int j = 0; j < 4; j++) {
                sum += q[i].weights[j];
                CHECK(q[i].weights[j] >= 0);
                CHECK(isfinite(q[i].weights[j]));
            }
            CHECK_NEAR(sum, 1, 1e-6);
            CHECK(isfinite(q[i].yaw) && isfinite(q[i].tilt) && q[i].half_size[0] > 0);
        }
    }
    fx_end(&f);
    cu_jobs_shutdown();
}

/* Destroying the module while bakes are in flight cancels them cleanly. */
TEST(runtime, destroy_while_baking) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    fixture f;
    if (!fx_begin(&f, "physical", NULL)) { cu_jobs_shutdown(); return; }
    cu_clouds_spawn(f.m);
    for (int k = 0; k < 3; k++) {
        cu_world_progress(f.w, 0.016);
        cu_jobs_dowork(0, 0);
    }
    fx_end(&f);
    CHECK_EQ_INT(cu_jobs_outstanding(), 0);
    cu_jobs_shutdown();
}
