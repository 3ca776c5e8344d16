/* test_bake_plan_runtime.c — the run time following a plan (cu_clouds_desc.plan): no
 * entity for a cloud with no products, only the planned products are baked, no cloud_shadow
 * system when no cloud casts a visible shadow, and a terrain-only scene allocates no cloud
 * textures — counted by the runtime itself (cu_clouds_query_textures) and by a fake GPU that
 * hands out ids, so a texture that is made would be seen by both. The views are baked at the
 * plan's resolutions and a reduced one is the full view box-filtered (a mip level of it); a bake
 * folder of `cumulus bake --plan` is loaded by a run with the same plan and refused by one without
 * (and the other way round); a moved copy is drawn with the set it shares, and survives the
 * removal of its original (a removed copy leaves no entity behind). Small bakes (views 8,
 * resolution 32 or 64, voxels 24). */
#include "plan/bake_plan.h"
#include <math.h>
#include <stdio.h>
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

/* The entity of scene cloud i (by its Cloud centre: an instance shown with another cloud's set
 * still stands at its own position). */
static cu_entity entity_at(const run *r, const cu_scene *s, int i) {
    cu_clouds_components cc = cu_clouds_query_components(r->m);
    cu_iter it = cu_query_iter(r->w, &(cu_query_desc){.with = {cc.cloud}});
    cu_entity e = {0};
    while (cu_iter_next(&it)) {
        const cu_cloud_c *c = cu_iter_column(&it, 0);
        for (int k = 0; k < it.count; k++)
            if (c[k].center[0] == s->clouds[i].position[0] && c[k].center[1] == s->clouds[i].position[1] &&
                c[k].center[2] == s->clouds[i].position[2])
                e = it.entities[k];
    }
    return e;
}

/* Max |a − box_k(b)| over every channel: a is b box-filtered by k (what the mip chain of b shows). */
static double box_diff(const cu_image *a, const cu_image *b, int k) {
    if (!a || !b || a->width * k != b->width || a->height * k != b->height) return INFINITY;
    double worst = 0;
    for (int y = 0; y < a->height; y++)
        for (int x = 0; x < a->width; x++)
            for (int c = 0; c < 4; c++) {
                double s = 0;
                for (int j = 0; j < k; j++)
                    for (int i = 0; i < k; i++)
                        s += b->rgba[4 * ((size_t)(k * y + j) * (size_t)b->width + (size_t)(k * x + i)) + (size_t)c];
                worst = fmax(worst, fabs(s / (k * k) - a->rgba[4 * ((size_t)y * (size_t)a->width + (size_t)x) + (size_t)c]));
            }
    return worst;
}

/* plan_low at 64 px for a 320×180 frame: cloud a keeps 64 px, b (15 km away) gets 16 px. */
static cu_plan low_plan(cu_scene *s) {
    *s = load("plan_low.json");
    small(s);
    s->bake.resolution = 64;
    cu_plan p;
    cu_error err = {0};
    CHECK_EQ_INT(cu_plan_make(s, &(cu_plan_inputs){.width = 320, .height = 180}, &p, &err), 0);
    return p;
}

TEST(bake_plan_runtime, views_are_baked_at_the_planned_resolution_as_mip_levels_of_the_full_ones) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s;
    cu_plan p = low_plan(&s);
    int a = 0, b = 1;
    CHECK_EQ_INT(p.clouds[a].resolution, 64);
    CHECK(p.clouds[b].resolution < 64);
    int kb = 64 / (p.clouds[b].resolution > 0 ? p.clouds[b].resolution : 1);
    run rp, rf;
    memset(&rp, 0, sizeof rp);
    memset(&rf, 0, sizeof rf);
    /* keep the ring images on the CPU to compare them */
    rp.w = cu_world_make(NULL);
    rp.m = cu_clouds_import(rp.w, &(cu_clouds_desc){.scene = &s, .plan = &p, .keep_images = true,
                                                   .gpu = {fake_layer, fake_shadow, fake_update, fake_destroy, &rp.gpu}});
    rf.w = cu_world_make(NULL);
    rf.m = cu_clouds_import(rf.w, &(cu_clouds_desc){.scene = &s, .keep_images = true,
                                                   .gpu = {fake_layer, fake_shadow, fake_update, fake_destroy, &rf.gpu}});
    CHECK(rp.m && rf.m);
    if (rp.m && rf.m) {
        cu_clouds_spawn(rp.m);
        cu_clouds_spawn(rf.m);
        CHECK(cu_clouds_bake_all(rp.m, rp.w, 60));
        CHECK(cu_clouds_bake_all(rf.m, rf.w, 60));
        double worst = 0;
        for (int i = 0; i < 2; i++) {
            cu_entity ep = entity_at(&rp, &s, i), ef = entity_at(&rf, &s, i);
            int k = i == b ? kb : 1;
            for (int v = 0; v < 8; v++) {
                const cu_image *ip = cu_clouds_view_image(rp.m, ep, v), *ifull = cu_clouds_view_image(rf.m, ef, v);
                CHECK(ip && ifull);
                if (!ip || !ifull) continue;
                CHECK_EQ_INT(ip->width, p.clouds[i].resolution);
                CHECK_EQ_INT(ifull->width, 64);
                worst = fmax(worst, box_diff(ip, ifull, k));
            }
        }
        printf("    planned views against the full views box-filtered: max |d| %.2e\n", worst);
        CHECK_MSG(worst < 1e-5, "a reduced view is not the full one box-filtered: %g", worst);
    }
    run_end(&rp);
    run_end(&rf);
    cu_plan_free(&p);
    cu_scene_free(&s);
    cu_jobs_shutdown();
}

TEST(bake_plan_runtime, a_planned_bake_folder_is_loaded_by_a_run_with_the_same_plan_only) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s;
    cu_plan p = low_plan(&s);
    char pruned[1024], full[1024];
    snprintf(pruned, sizeof pruned, "%s/low_pruned", cu_test_tmpdir());
    snprintf(full, sizeof full, "%s/low_full", cu_test_tmpdir());
    cu_error err = {0};
    cu_bake_report rep;
    cu_plan pb;
    /* `cumulus bake --plan`: the same scene and plan inputs give the same plan */
    CHECK_MSG(cu_bake_scene_planned(&(cu_bake_desc){.scene = &s, .out_dir = pruned, .threads = 2},
                                    &(cu_plan_inputs){.width = 320, .height = 180}, &pb, &rep, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(rep.under_views, 0);
    CHECK_EQ_INT(pb.clouds[1].resolution, p.clouds[1].resolution);
    cu_plan_free(&pb);
    CHECK_MSG(cu_bake_scene(&(cu_bake_desc){.scene = &s, .out_dir = full, .threads = 2}, &rep, &err) == 0, "%s", err.msg);
    struct { const char *dir; bool plan; int loaded; } cases[] = {
        {pruned, true, 2},  /* the run following the plan finds both sets: nothing left to bake */
        {pruned, false, 0}, /* a run without the plan does not take the pruned sets for full ones */
        {full, false, 2},   /* ... and takes a full bake (so the case above can tell) */
        {full, true, 0},    /* the planned run does not take views at another resolution either */
    };
    for (int c = 0; c < 4; c++) {
        run r;
        memset(&r, 0, sizeof r);
        r.w = cu_world_make(NULL);
        r.m = cu_clouds_import(r.w, &(cu_clouds_desc){.scene = &s, .plan = cases[c].plan ? &p : NULL, .no_bake = true,
                                                     .gpu = {fake_layer, fake_shadow, fake_update, fake_destroy, &r.gpu}});
        CHECK(r.m != NULL);
        if (!r.m) continue;
        r.spawned = cu_clouds_spawn(r.m);
        int loaded = -1;
        CHECK(cu_clouds_load_manifest(r.m, cases[c].dir, &loaded, &err) == 0);
        CHECK_MSG(loaded == cases[c].loaded, "case %d: %d sets loaded, expected %d", c, loaded, cases[c].loaded);
        CHECK_EQ_INT(cu_clouds_incomplete(r.m), 2 - cases[c].loaded);
        cu_clouds_textures t = cu_clouds_query_textures(r.m);
        if (c == 0) CHECK_EQ_INT(t.layers, 2 * 8);    /* ring views only: the plan has no under views */
        if (c == 2) CHECK_EQ_INT(t.layers, 2 * 9);    /* ring + under views */
        if (c == 0) CHECK(cu_clouds_bake_all(r.m, r.w, 5)); /* complete without a single bake job */
        run_end(&r);
    }
    cu_plan_free(&p);
    cu_scene_free(&s);
    cu_jobs_shutdown();
}

TEST(bake_plan_runtime, a_moved_copy_is_shown_with_the_set_it_shares) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s = load("plan_duplicates.json"); /* a_moved shares a's set (ring_phi0 0); a_yawed, a_higher do not */
    small(&s);
    cu_plan p;
    cu_error err = {0};
    CHECK_EQ_INT(cu_plan_make(&s, &(cu_plan_inputs){0}, &p, &err), 0);
    int a = -1, moved = -1;
    for (int i = 0; i < s.cloud_count; i++) {
        if (strcmp(s.clouds[i].name, "a") == 0) a = i;
        if (strcmp(s.clouds[i].name, "a_moved") == 0) moved = i;
    }
    CHECK(a >= 0 && moved >= 0);
    if (a < 0 || moved < 0) { cu_plan_free(&p); cu_scene_free(&s); cu_jobs_shutdown(); return; }
    CHECK_EQ_INT(p.clouds[moved].source, a);
    CHECK_EQ_INT(p.baked_sets, 3);
    run r;
    run_begin(&r, &s, &p);
    CHECK(r.baked);
    CHECK_EQ_INT(r.spawned, 4); /* every cloud is drawn */
    unsigned per_set = 8 + 1;   /* ring + under views (layers) */
    cu_clouds_textures tx = cu_clouds_query_textures(r.m);
    CHECK_MSG(tx.layers_made == 3 * per_set, "%d layers made", (int)tx.layers_made); /* 3 sets baked, 4 clouds drawn */
    CHECK_EQ_INT(tx.layers, 3 * per_set);
    cu_entity ea = entity_at(&r, &s, a), em = entity_at(&r, &s, moved);
    CHECK(ea.id && em.id && ea.id != em.id);
    CHECK(cu_clouds_view_texture(r.m, em, 0) != 0 && cu_clouds_view_texture(r.m, em, 0) == cu_clouds_view_texture(r.m, ea, 0));
    const cu_cloud_c *cm = cu_get(r.w, em, cu_clouds_query_components(r.m).cloud);
    CHECK(cm && cm->center[0] == s.clouds[moved].position[0] && cm->center[2] == s.clouds[moved].position[2]);
    run_end(&r);
    /* without the plan every cloud bakes its own set */
    run_begin(&r, &s, NULL);
    CHECK_EQ_INT(cu_clouds_query_textures(r.m).layers_made, 4 * per_set);
    run_end(&r);
    cu_plan_free(&p);
    cu_scene_free(&s);
    cu_jobs_shutdown();
}

static int count_entities(const run *r) {
    cu_clouds_components cc = cu_clouds_query_components(r->m);
    cu_iter it = cu_query_iter(r->w, &(cu_query_desc){.with = {cc.cloud}});
    int n = 0;
    while (cu_iter_next(&it)) n += it.count;
    return n;
}

/* A scene without cloud `name` (a copy of s, every other cloud as it was). */
static cu_scene without(const cu_scene *s, const char *name) {
    cu_scene o;
    CHECK(cu_reflect_copy(&cu_type_scene, &o, s));
    int w = 0;
    for (int i = 0; i < o.cloud_count; i++) {
        if (strcmp(o.clouds[i].name, name) == 0) {
            cu_reflect_free(&cu_type_cloud, &o.clouds[i]);
            continue;
        }
        o.clouds[w++] = o.clouds[i];
    }
    o.cloud_count = w;
    return o;
}

/* Under a plan a copy is drawn with its original's set (above). Removing the original from the
 * scene (a reload, the editor's delete) must leave the copy drawn — its entity then shows its own
 * set, which is baked — and removing the copy must leave no entity at its place (it was an entity
 * of the original's set, standing elsewhere). */
TEST(bake_plan_runtime, removing_the_original_or_the_copy_of_a_share) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) { CHECK(0); return; }
    cu_scene s = load("plan_duplicates.json");
    small(&s);
    cu_plan p;
    cu_error err = {0};
    CHECK_EQ_INT(cu_plan_make(&s, &(cu_plan_inputs){0}, &p, &err), 0);
    for (int pass = 0; pass < 2; pass++) {
        const char *gone = pass == 0 ? "a" : "a_moved";
        run r;
        run_begin(&r, &s, &p);
        CHECK(r.baked);
        CHECK_EQ_INT(count_entities(&r), 4);
        cu_scene t = without(&s, gone);
        int changed = 0;
        CHECK_EQ_INT(cu_clouds_reload_scene(r.m, &t, &changed, &err), 0);
        CHECK_MSG(cu_clouds_bake_all(r.m, r.w, 60), "removing %s: the rest does not bake", gone);
        CHECK_MSG(count_entities(&r) == 3, "removing %s: %d entities left", gone, count_entities(&r));
        for (int i = 0; i < t.cloud_count; i++) {
            cu_entity e = entity_at(&r, &t, i);
            CHECK_MSG(e.id != 0, "removing %s: no entity for %s", gone, t.clouds[i].name);
            if (e.id) CHECK_MSG(cu_clouds_view_texture(r.m, e, 0) != 0, "removing %s: %s is not drawn", gone, t.clouds[i].name);
        }
        int si_gone = -1;
        for (int i = 0; i < s.cloud_count; i++)
            if (strcmp(s.clouds[i].name, gone) == 0) si_gone = i;
        CHECK_MSG(si_gone >= 0 && entity_at(&r, &s, si_gone).id == 0, "removing %s: an entity is left at its place", gone);
        cu_scene_free(&t);
        run_end(&r);
    }
    cu_plan_free(&p);
    cu_scene_free(&s);
    cu_jobs_shutdown();
}
