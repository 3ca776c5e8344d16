/* test_bake_plan_runtime.c — the run time following a plan (issue 11, cu_clouds_desc.plan): no
 * entity for a cloud with no products, only the planned products are baked, no cloud_shadow
 * system when no cloud casts a visible shadow, and a terrain-only scene allocates no cloud
 * textures — counted by the runtime itself (cu_clouds_query_textures) and by a fake GPU that
 * hands out ids, so a texture that is made would be seen by both. Small bakes (views 8,
 * resolution 32, voxels 24). */
#include <string.h>

#include "billboard/cloud_runtime.h"
#include "jobs/jobs.h"
#include "plan/plan.h"
#include "tests/test.h"

typedef struct fake_gpu {
    int made, live;
} fake_gpu;

static uint32_t fake_layer(void *user, const cu_image *img) {
    (void)img;
    fake_gpu *g = user;
    g->live++;
    return (uint32_t)++g->made;
}
static uint32_t fake_shadow(void *user, const float *lit, int w, int h) {
    (void)lit, (void)w, (void)h;
    fake_gpu *g = user;
    g->live++;
    return (uint32_t)++g->made;
}
static bool fake_update(void *user, uint32_t id, const float *lit) {
    (void)user, (void)id, (void)lit;
    return true;
}
static void fake_destroy(void *user, uint32_t id) {
    (void)id;
    ((fake_gpu *)user)->live--;
}

static cu_scene load(const char *name) {
    cu_scene s;
    cu_error err = {0};
    char p[1024];
    snprintf(p, sizeof p, "%s/assets/scenes/%s", CUMULUS_SOURCE_DIR, name);
    CHECK_MSG(cu_scene_load_file(&s, p, &err) == 0, "%s: %s", name, err.msg);
    return s;
}

static void small(cu_scene *s) {
    s->bake.views = 8;
    s->bake.resolution = 32;
    s->bake.voxels = 24;
    s->bake.orders = 2;
    for (int i = 0; i < s->cloud_count; i++) s->clouds[i].has_bake = false;
}

typedef struct run {
    cu_world *w;
    cu_clouds *m;
    fake_gpu gpu;
    int spawned;
    bool baked;
} run;

static void run_begin(run *r, const cu_scene *s, const cu_plan *p) {
    memset(r, 0, sizeof *r);
    r->w = cu_world_make(NULL);
    cu_clouds_desc d = {.scene = s, .plan = p,
                        .gpu = {fake_layer, fake_shadow, fake_update, fake_destroy, &r->gpu}};
    r->m = cu_clouds_import(r->w, &d);
    CHECK(r->m != NULL);
    if (!r->m) return;
    r->spawned = cu_clouds_spawn(r->m);
    cu_clouds_set_observer(r->m, cu_v3_from(s->camera.eye), cu_v3_from(s->camera.look));
    r->baked = cu_clouds_bake_all(r->m, r->w, 60);
}

static void run_end(run *r) {
    cu_clouds_destroy(r->m);
    cu_world_destroy(r->w);
    CHECK_EQ_INT(r->gpu.live, 0); /* every texture made was destroyed */
}

TEST(bake_plan_runtime, terrain_only_allocates_no_cloud_textures) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s = load("terrain_only.json");
    cu_plan p;
    cu_error err = {0};
    CHECK_EQ_INT(cu_plan_make(&s, &(cu_plan_inputs){0}, &p, &err), 0);
    run r;
    run_begin(&r, &s, &p);
    CHECK(r.baked);
    CHECK_EQ_INT(r.spawned, 0);
    cu_clouds_textures t = cu_clouds_query_textures(r.m);
    CHECK_EQ_INT(t.layers, 0);
    CHECK_EQ_INT(t.shadow_maps, 0);
    CHECK_EQ_INT(t.images, 0);
    CHECK(t.layers_made == 0);
    CHECK_EQ_INT(r.gpu.made, 0);
    CHECK_EQ_INT(cu_clouds_query_components(r.m).shadow_system.id, 0);
    run_end(&r);
    cu_plan_free(&p);
    cu_scene_free(&s);
    cu_jobs_shutdown();
}

TEST(bake_plan_runtime, only_planned_products_are_baked_and_shadows_need_a_caster) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s = load("plan_low.json"); /* bounds below the clouds, calibrated: no under views; shadows off */
    small(&s);
    cu_plan p;
    cu_error err = {0};
    CHECK_EQ_INT(cu_plan_make(&s, &(cu_plan_inputs){0}, &p, &err), 0);
    CHECK_EQ_INT(p.under_views, 0);
    /* following the plan: ring views only */
    run r;
    run_begin(&r, &s, &p);
    CHECK(r.baked);
    CHECK_EQ_INT(r.spawned, 2);
    cu_clouds_textures t = cu_clouds_query_textures(r.m);
    CHECK_EQ_INT(t.layers, 2 * 8);
    CHECK_EQ_INT(r.gpu.made, 2 * 8);
    CHECK(t.layers_made == 2 * 8);
    CHECK_EQ_INT(t.images, 0); /* no under views, no transmittance maps, ring images not kept */
    run_end(&r);
    /* the same scene without the plan bakes the under views and maps too (the counters can fail) */
    run_begin(&r, &s, NULL);
    CHECK(r.baked);
    t = cu_clouds_query_textures(r.m);
    CHECK_EQ_INT(t.layers, 2 * 9);
    CHECK_EQ_INT(t.images, 2 * 2);
    run_end(&r);
    cu_plan_free(&p);

    /* physical shadows but no terrain: no visible shadow, so no cloud_shadow system with the plan */
    s.shadows = CU_SHADOWS_PHYSICAL;
    s.has_terrain = false;
    CHECK_EQ_INT(cu_plan_make(&s, &(cu_plan_inputs){0}, &p, &err), 0);
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s, .plan = &p, .no_bake = true});
    CHECK(m && cu_clouds_query_components(m).shadow_system.id == 0);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    w = cu_world_make(NULL);
    m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &s, .no_bake = true});
    CHECK(m && cu_clouds_query_components(m).shadow_system.id != 0); /* without the plan: scheduled */
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_plan_free(&p);
    cu_scene_free(&s);
    cu_jobs_shutdown();
}
