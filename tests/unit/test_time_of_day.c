/* test_time_of_day.c — the sun moving at run time (docs/time_of_day.md), headless (no window, no
 * GPU): a change of the sun's direction never makes a drawn cloud undrawn (no generation, no
 * pending state, every frame draws every cloud), the views are relit from the kept voxel grid
 * (voxelisations stay one per cloud), a relit view equals a fresh bake for that sun byte for byte
 * with 1 or 2 workers and 1 or 2 threads per job, relight view jobs still queued when a newer light
 * field arrives are superseded, a relit layer cross-fades in over fade_time (the old texture is
 * drawn beside the new one, then released), and a shape edit during a relight still never shows
 * a stale view. Clouds are tiny (views 8, resolution 48, voxels 24).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/cloud_runtime.h"
#include "core/util.h"
#include "jobs/jobs.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [%.17g, %.17g, %.17g]},"
    " \"shadows\": \"off\","
    " \"bake\": {\"views\": 8, \"resolution\": %d, \"voxels\": 24, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [200, 1500, -100], \"extinction\": %g,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]},"
    "  {\"name\": \"b\", \"position\": [-900, 1300, 700], \"extinction\": 0.02, \"yaw\": 30,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [300, 200, 250], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

/* The sun at elevation el, azimuth az (degrees). */
static void sun_at(double el, double az, double d[3]) {
    d[0] = cos(el * CU_DEG) * cos(az * CU_DEG);
    d[1] = sin(el * CU_DEG);
    d[2] = cos(el * CU_DEG) * sin(az * CU_DEG);
}

static bool load_scene_res(cu_scene *s, const double sun[3], double ext_a, int res) {
    char text[4096];
    snprintf(text, sizeof text, k_scene, sun[0], sun[1], sun[2], res, ext_a);
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(s, text, strlen(text), "test", &err);
    CHECK_MSG(st == 0, "scene: %s", err.msg);
    return st == 0;
}

static bool load_scene(cu_scene *s, const double sun[3], double ext_a) { return load_scene_res(s, sun, ext_a, 48); }

static bool same_image(const cu_image *a, const cu_image *b) {
    return a && b && a->width == b->width && a->height == b->height &&
           memcmp(a->rgba, b->rgba, (size_t)a->width * (size_t)a->height * 4 * sizeof(float)) == 0;
}

static double angle_deg(const double a[3], const double b[3]) {
    double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), nb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    double c = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (na * nb);
    return acos(fmax(-1.0, fmin(1.0, c))) / CU_DEG;
}

static void frame(cu_clouds *m, cu_world *w, double dt) {
    (void)m;
    cu_world_progress(w, dt);
    cu_jobs_dowork(0, 0);
}

/* Frames until nothing is in flight and every entity's lighting is within max_deg of sun. */
static bool settle(cu_clouds *m, cu_world *w, const cu_entity *e, int ne, const double sun[3], double max_deg) {
    for (int guard = 0; guard < 40000; guard++) {
        frame(m, w, 0.02);
        bool ok = cu_jobs_outstanding() == 0;
        for (int i = 0; i < ne && ok; i++) {
            double lit[3];
            ok = cu_clouds_lit_sun(m, e[i], lit) && angle_deg(lit, sun) <= max_deg;
        }
        if (ok) {
            for (int k = 0; k < 30; k++) frame(m, w, 0.02); /* the last fades end */
            if (cu_jobs_outstanding() == 0) return true;
        }
        cu_jobs_flush(0.002);
    }
    return false;
}

/* The sun moving 1° per frame for 120 frames over two baked clouds: every frame draws both, no
 * generation is bumped, no edit counted, and the views are relit from the kept grids. */
TEST(time_of_day, light_change_never_undraws_and_reuses_the_grid) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1})) { CHECK(0); return; }
    double s0[3];
    sun_at(30, 10, s0);
    cu_scene sc;
    if (!load_scene(&sc, s0, 0.01)) { cu_jobs_shutdown(); return; }
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc});
    cu_entity e[2] = {cu_clouds_spawn_one(m, 0, NULL), cu_clouds_spawn_one(m, 1, NULL)};
    cu_clouds_set_observer(m, cu_v3_make(-3000, 50, 0), cu_v3_make(0, 1500, 0));
    CHECK(cu_clouds_bake_all(m, w, 120));
    cu_clouds_stats st0 = cu_clouds_query_stats(m);
    CHECK_EQ_INT((int)st0.voxelisations, 2);
    int undrawn = 0, not_full = 0;
    double sun[3] = {0};
    for (int f = 0; f < 120; f++) {
        sun_at(30 + 0.5 * f, 10 + f, sun);
        cu_clouds_set_sun(m, sun);
        frame(m, w, 1.0 / 30);
        const cu_cloud_quad *q;
        if (cu_clouds_quads(m, &q) != 2) undrawn++;
        for (int i = 0; i < 2; i++) {
            const cu_cloud_views_c *v = cu_get(w, e[i], cu_clouds_query_components(m).views);
            if (!v || v->state != CU_VIEWS_FULL) not_full++;
            double lit[3];
            if (!cu_clouds_lit_sun(m, e[i], lit)) undrawn++;
        }
        cu_jobs_flush(0.005);
    }
    CHECK_EQ_INT(undrawn, 0);
    CHECK_EQ_INT(not_full, 0); /* a relight keeps the state: full stays full */
    CHECK(settle(m, w, e, 2, sun, CU_CLOUDS_RELIGHT_ANGLE + 1e-9));
    cu_clouds_stats st = cu_clouds_query_stats(m);
    CHECK_EQ_INT((int)st.edits, 0);
    CHECK_EQ_INT((int)st.stale_dropped, 0);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 0);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 1).generation, 0);
    CHECK_EQ_INT((int)st.voxelisations, 2); /* never voxelised again */
    CHECK_MSG(st.relights >= 4, "relights %llu", (unsigned long long)st.relights);
    CHECK_MSG(st.relit_views >= 20, "relit views %llu", (unsigned long long)st.relit_views);
    printf("  120 frames at 1°/frame: %llu relights, %llu relit views, %llu superseded, 2 voxelisations\n",
           (unsigned long long)st.relights, (unsigned long long)st.relit_views, (unsigned long long)st.superseded);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&sc);
    cu_jobs_shutdown();
}

/* Relit from the kept grid for sun S1 = a fresh bake under S1, every slot, byte for byte, with 1 or
 * 2 workers and 1 or 2 threads inside each job. */
static void relit_views_equal(bool split) {
    double s0[3], s1[3];
    sun_at(25, 40, s0);
    sun_at(40, 70, s1);
    cu_scene sc0, sc1;
    if (!load_scene(&sc0, s0, 0.01) || !load_scene(&sc1, s1, 0.01)) return;
    if (split) { /* the ambient light split by source (docs/time_of_day.md §7) */
        sc0.sun.ambient_layout = sc1.sun.ambient_layout = CU_AMBIENT_SPLIT;
        sc0.sun.ambient[0] = sc1.sun.ambient[0] = 0.04;
    }
    cu_image ref[10] = {{0}};
    for (int run = 0; run < 3; run++) {
        if (split && run == 1) continue; /* split: the reference run, then 2 workers × 2 threads */
        int workers = run == 0 ? 1 : 2, inner = run == 2 ? 2 : 1;
        if (cu_jobs_setup(&(cu_jobs_desc){.threads = workers})) { CHECK(0); break; }
        if (run == 0) { /* the reference: a fresh bake under S1 */
            cu_world *w = cu_world_make(NULL);
            cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc1, .keep_images = true});
            cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
            CHECK(cu_clouds_bake_all(m, w, 120));
            for (int k = 0; k < 10; k++) {
                const cu_image *im = cu_clouds_view_image(m, e, k);
                CHECK(im != NULL);
                if (im && cu_image_alloc(&ref[k], im->width, im->height) == 0)
                    memcpy(ref[k].rgba, im->rgba, (size_t)im->width * (size_t)im->height * 4 * sizeof(float));
                int split_px = 0; /* a split view's G (unit sky) is not its R (the sun's) */
                for (size_t p = 0; im && p < (size_t)im->width * (size_t)im->height; p++)
                    split_px += im->rgba[4 * p + 1] != im->rgba[4 * p];
                CHECK_MSG(split && k < 9 ? split_px > 0 : split_px == 0, "slot %d: %d split pixels", k, split_px); /* 9: the transmittance map */
            }
            cu_clouds_destroy(m);
            cu_world_destroy(w);
        }
        cu_world *w = cu_world_make(NULL);
        cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc0, .keep_images = true, .bake_threads = inner});
        cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
        cu_clouds_set_observer(m, cu_v3_make(-3000, 50, 0), cu_v3_make(200, 1500, -100));
        CHECK(cu_clouds_bake_all(m, w, 120));
        const cu_image *before = cu_clouds_view_image(m, e, 0);
        CHECK(before && !same_image(before, &ref[0])); /* S0's view differs from S1's */
        cu_clouds_set_sun(m, s1);
        CHECK(settle(m, w, &e, 1, s1, 1e-9));
        int same = 0;
        for (int k = 0; k < 10; k++) same += same_image(cu_clouds_view_image(m, e, k), &ref[k]);
        CHECK_MSG(same == 10, "workers %d, threads %d: %d of 10 slots equal the fresh bake", workers, inner, same);
        cu_clouds_stats st = cu_clouds_query_stats(m);
        CHECK_EQ_INT((int)st.voxelisations, 1);
        CHECK_EQ_INT((int)st.relights, 1);
        CHECK_EQ_INT((int)st.relit_views, 10);
        cu_clouds_destroy(m);
        cu_world_destroy(w);
        cu_jobs_shutdown();
    }
    for (int k = 0; k < 10; k++) cu_image_free(&ref[k]);
    cu_scene_free(&sc0);
    cu_scene_free(&sc1);
}

TEST(time_of_day, relit_views_equal_a_fresh_bake_for_that_sun) { relit_views_equal(false); }

/* The same with the ambient light split by source: R (the sun's), G and B (a unit sky's and
 * ground's) of every relit view equal the fresh bake's. */
TEST(time_of_day, relit_split_views_equal_a_fresh_bake_for_that_sun) { relit_views_equal(true); }

/* The sun moves on through ten positions while the first relight runs: no work is done for the
 * suns in between (the next relight takes the newest sun), the work in flight never exceeds the
 * scheduler's threads + 1, and in the end every view is lit for the last sun. */
TEST(time_of_day, suns_in_between_are_superseded) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1})) { CHECK(0); return; }
    double s0[3], s1[3];
    sun_at(30, 0, s0);
    cu_scene sc;
    /* views of 192² take a few ms each: the suns below are all set while the first relight runs */
    if (!load_scene_res(&sc, s0, 0.01, 192)) { cu_jobs_shutdown(); return; }
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc, .keep_images = true});
    cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
    cu_clouds_set_observer(m, cu_v3_make(-3000, 50, 0), cu_v3_make(200, 1500, -100));
    CHECK(cu_clouds_bake_all(m, w, 120));
    int most = 0;
    for (int i = 1; i <= 10; i++) {
        sun_at(30 + 2 * i, 3 * i, s1);
        cu_clouds_set_sun(m, s1);
        frame(m, w, 0.02);
        if (cu_jobs_outstanding() > most) most = cu_jobs_outstanding();
    }
    CHECK(settle(m, w, &e, 1, s1, 1e-9));
    cu_clouds_stats st = cu_clouds_query_stats(m);
    CHECK_MSG(st.relights <= 3, "relights %llu for 10 suns", (unsigned long long)st.relights);
    CHECK_MSG(st.relit_views <= 3 * 10, "relit views %llu", (unsigned long long)st.relit_views);
    CHECK(most <= 2); /* threads + 1 */
    CHECK_EQ_INT((int)st.voxelisations, 1);
    CHECK_EQ_INT((int)st.edits, 0);
    int lit_last = 0;
    for (int k = 0; k < 10; k++) lit_last += cu_clouds_view_image(m, e, k) != NULL;
    CHECK_EQ_INT(lit_last, 10);
    printf("  10 suns in a row: %llu relights, %llu relit views, %llu superseded, at most %d jobs in flight\n",
           (unsigned long long)st.relights, (unsigned long long)st.relit_views, (unsigned long long)st.superseded, most);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&sc);
    cu_jobs_shutdown();
}

typedef struct fake_gpu { uint32_t next; uint32_t destroyed[8192]; int ndestroyed; } fake_gpu;
static uint32_t fake_layer(void *user, const cu_image *img) {
    (void)img;
    return ++((fake_gpu *)user)->next;
}
static void fake_destroy(void *user, uint32_t id) {
    fake_gpu *g = user;
    if (g->ndestroyed < 8192) g->destroyed[g->ndestroyed++] = id;
}
static bool fake_was_destroyed(const fake_gpu *g, uint32_t id) {
    for (int i = 0; i < g->ndestroyed; i++)
        if (g->destroyed[i] == id) return true;
    return false;
}

/* A relit layer cross-fades in: the quad draws the old texture beside the new one with a share that
 * falls from 1 to 0 over fade_time of progress time, then the old texture is released. */
TEST(time_of_day, relit_layers_cross_fade) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1})) { CHECK(0); return; }
    double s0[3], s1[3];
    sun_at(30, 0, s0);
    sun_at(36, 10, s1);
    cu_scene sc;
    if (!load_scene(&sc, s0, 0.01)) { cu_jobs_shutdown(); return; }
    static fake_gpu gpu;
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc, .gpu = {.layer_make = fake_layer, .destroy = fake_destroy,
                                                                                 .user = &gpu},
                                                          .fade_time = 0.4});
    cu_clouds_spawn_one(m, 0, NULL);
    cu_clouds_set_observer(m, cu_v3_make(-3000, 50, 0), cu_v3_make(200, 1500, -100));
    CHECK(cu_clouds_bake_all(m, w, 120));
    const cu_cloud_quad *q;
    CHECK_EQ_INT(cu_clouds_quads(m, &q), 1);
    uint32_t old_front = q[0].layers[0].id;
    CHECK(old_front != 0 && q[0].fade[0] == 0 && q[0].prev[0].id == 0);
    cu_clouds_set_sun(m, s1);
    /* until the front layer changes: the relit one, with the old one fading out beside it */
    int guard = 0;
    while (guard++ < 20000) {
        cu_world_progress(w, 0); /* no time passes: the fade waits */
        cu_jobs_dowork(0, 0);
        CHECK_EQ_INT(cu_clouds_quads(m, &q), 1);
        if (q[0].layers[0].id != old_front) break;
        cu_jobs_flush(0.001);
    }
    CHECK(q[0].layers[0].id != old_front);
    CHECK_EQ_INT((int)q[0].prev[0].id, (int)old_front);
    CHECK_NEAR(q[0].fade[0], 1.0, 1e-6);
    CHECK(!fake_was_destroyed(&gpu, old_front));
    double last = 1.0;
    bool falling = true;
    for (int f = 0; f < 3; f++) { /* 0.1 s per frame: 0.75, 0.5, 0.25 */
        cu_world_progress(w, 0.1);
        cu_jobs_dowork(0, 0);
        cu_clouds_quads(m, &q);
        falling &= q[0].prev[0].id == old_front && q[0].fade[0] < last && q[0].fade[0] > 0;
        CHECK_NEAR(q[0].fade[0], 0.75 - 0.25 * f, 1e-6);
        last = q[0].fade[0];
    }
    CHECK(falling);
    cu_world_progress(w, 0.1001);
    cu_jobs_dowork(0, 0);
    cu_clouds_quads(m, &q);
    CHECK(q[0].fade[0] == 0 && q[0].prev[0].id == 0);
    CHECK(fake_was_destroyed(&gpu, old_front));
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&sc);
    cu_jobs_shutdown();
}

/* A shape edit while a relight is in flight: still an edit (a new generation, the cloud pending
 * with no stale view shown), and the views that come are the edited cloud's for the new sun. */
TEST(time_of_day, shape_edit_during_relight_never_shows_stale_views) {
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1})) { CHECK(0); return; }
    double s0[3], s1[3];
    sun_at(30, 0, s0);
    sun_at(40, 30, s1);
    cu_scene sc0, sc1e;
    if (!load_scene(&sc0, s0, 0.01) || !load_scene(&sc1e, s1, 0.03)) { cu_jobs_shutdown(); return; }
    /* the reference: the edited cloud baked fresh under S1 */
    cu_image ref[10] = {{0}};
    {
        cu_world *w = cu_world_make(NULL);
        cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc1e, .keep_images = true});
        cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
        CHECK(cu_clouds_bake_all(m, w, 120));
        for (int k = 0; k < 10; k++) {
            const cu_image *im = cu_clouds_view_image(m, e, k);
            if (im && cu_image_alloc(&ref[k], im->width, im->height) == 0)
                memcpy(ref[k].rgba, im->rgba, (size_t)im->width * (size_t)im->height * 4 * sizeof(float));
        }
        cu_clouds_destroy(m);
        cu_world_destroy(w);
    }
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc0, .keep_images = true});
    cu_entity e = cu_clouds_spawn_one(m, 0, NULL);
    cu_clouds_set_observer(m, cu_v3_make(-3000, 50, 0), cu_v3_make(200, 1500, -100));
    CHECK(cu_clouds_bake_all(m, w, 120));
    cu_clouds_set_sun(m, s1);
    frame(m, w, 0.02); /* the relight job goes out */
    CHECK(cu_jobs_outstanding() >= 1);
    CHECK_EQ_INT(cu_clouds_edit(m, 0, &sc1e.clouds[0]), 0);
    CHECK_EQ_INT((int)cu_clouds_query_set(m, 0).generation, 1);
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_PENDING);
    const cu_cloud_quad *q;
    CHECK_EQ_INT(cu_clouds_quads(m, &q), 0); /* not drawn: the old shape's views are gone */
    int stale_shown = 0;
    for (int guard = 0; guard < 40000; guard++) {
        frame(m, w, 0.02);
        for (int k = 0; k < 10; k++) {
            const cu_image *im = cu_clouds_view_image(m, e, k);
            if (im && !same_image(im, &ref[k])) stale_shown++;
        }
        if (cu_clouds_query_set(m, 0).state == CU_VIEWS_FULL && cu_jobs_outstanding() == 0) break;
        cu_jobs_flush(0.001);
    }
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_FULL);
    CHECK_EQ_INT(stale_shown, 0);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    for (int k = 0; k < 10; k++) cu_image_free(&ref[k]);
    cu_scene_free(&sc0);
    cu_scene_free(&sc1e);
    cu_jobs_shutdown();
}



/* ---- the ground shadow map, rebuilt over frames (docs/time_of_day.md §8) ---------------------- */

static const char *k_shadow_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"terrain\": {\"seed\": 3, \"size\": 8000, \"resolution\": 65, \"height\": 300},"
    " \"shadows\": \"%s\","
    " \"bake\": {\"views\": 8, \"resolution\": 24, \"voxels\": 20, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [200, 1500, -100], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]},"
    "  {\"name\": \"b\", \"position\": [-300, 1300, 200], \"extinction\": 0.02, \"yaw\": 30,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [300, 200, 250], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

typedef struct map_copy {
    float *lit;
    int w, h;
    double origin[2], extent[2];
    uint64_t version;
} map_copy;

static map_copy copy_map(const cu_clouds *m) {
    map_copy c = {0};
    cu_clouds_shadow_map s = cu_clouds_query_shadow(m);
    if (!s.lit) return c;
    c.lit = malloc(sizeof(float) * (size_t)s.width * (size_t)s.height);
    if (c.lit) memcpy(c.lit, s.lit, sizeof(float) * (size_t)s.width * (size_t)s.height);
    c.w = s.width;
    c.h = s.height;
    memcpy(c.origin, s.origin, sizeof c.origin);
    memcpy(c.extent, s.extent, sizeof c.extent);
    c.version = s.version;
    return c;
}

static bool same_map(const cu_clouds *m, const map_copy *c) {
    cu_clouds_shadow_map s = cu_clouds_query_shadow(m);
    return s.lit && c->lit && s.width == c->w && s.height == c->h && !memcmp(s.origin, c->origin, sizeof c->origin) &&
           !memcmp(s.extent, c->extent, sizeof c->extent) &&
           !memcmp(s.lit, c->lit, sizeof(float) * (size_t)c->w * (size_t)c->h);
}

/* Two modules over the same scene, one rebuilding its ground map a few rows per progress
 * (shadow_budget 600 caster-texels), one in the progress its casters change (shadow_budget < 0,
 * the synchronous map): after a caster moves, every frame of the first shows the old map whole
 * until the new one is swapped in, and the new one has the synchronous one's bytes; physical
 * shadows with 1 and 2 workers, paper shadows with 2. The map holds cu_clouds_shadow_at at its texel centres. */
TEST(time_of_day, shadow_build_same_bytes) {
    const char *modes[] = {"physical", "paper"};
    for (int threads = 1; threads <= 2; threads++)
        for (int mi = 0; mi < 2; mi++) {
            if (threads == 1 && mi == 1) continue; /* paper shadows: 2 workers only (time under TSan) */
            if (cu_jobs_setup(&(cu_jobs_desc){.threads = threads})) { CHECK(0); return; }
            char text[4096];
            snprintf(text, sizeof text, k_shadow_scene, modes[mi]);
            cu_scene sc;
            cu_error err = {0};
            if (cu_scene_load_memory(&sc, text, strlen(text), "test", &err)) {
                CHECK_MSG(0, "scene: %s", err.msg);
                cu_jobs_shutdown();
                return;
            }
            cu_world *w[2];
            cu_clouds *m[2];
            cu_entity e[2][2];
            for (int k = 0; k < 2; k++) {
                w[k] = cu_world_make(NULL);
                m[k] = cu_clouds_import(w[k], &(cu_clouds_desc){.scene = &sc, .shadow_budget = k == 0 ? 600 : -1});
                e[k][0] = cu_clouds_spawn_one(m[k], 0, NULL);
                e[k][1] = cu_clouds_spawn_one(m[k], 1, NULL);
                cu_clouds_set_observer(m[k], cu_v3_make(-3000, 50, 0), cu_v3_make(0, 1500, 0));
                CHECK(cu_clouds_bake_all(m[k], w[k], 120)); /* finishes the map */
            }
            map_copy m0 = copy_map(m[0]), s0 = copy_map(m[1]);
            CHECK_MSG(m0.lit && same_map(m[1], &m0), "%s, %d worker(s): the first maps differ", modes[mi], threads);
            CHECK(!cu_clouds_shadow_building(m[0]));
            /* cloud a moves 150 m east in both */
            for (int k = 0; k < 2; k++) {
                cu_cloud_c *c = cu_get(w[k], e[k][0], cu_clouds_query_components(m[k]).cloud);
                CHECK(c != NULL);
                if (c) c->center[0] += 150;
            }
            frame(m[1], w[1], 1.0 / 30);
            CHECK(cu_clouds_query_shadow(m[1]).version > s0.version && !cu_clouds_shadow_building(m[1]));
            map_copy s1 = copy_map(m[1]);
            CHECK(s1.lit && !same_map(m[1], &m0)); /* the move changed the map */
            int frames = 0, torn = 0;
            for (; frames < 10000; frames++) {
                frame(m[0], w[0], 1.0 / 30);
                if (cu_clouds_query_shadow(m[0]).version != m0.version) break;
                CHECK(cu_clouds_shadow_building(m[0]));
                torn += !same_map(m[0], &m0); /* the old map, whole, until the swap */
            }
            CHECK_EQ_INT(torn, 0);
            CHECK_MSG(frames >= 2, "%s: the rebuild took %d frames: not spread", modes[mi], frames);
            CHECK_MSG(same_map(m[0], &s1), "%s, %d worker(s): the map rebuilt over %d frames differs from the synchronous one",
                      modes[mi], threads, frames + 1);
            CHECK_EQ_INT((int)cu_clouds_query_stats(m[0]).shadow_frames_max, frames + 1);
            cu_clouds_shadow_map g = cu_clouds_query_shadow(m[0]);
            double worst = 0, lo = 1;
            for (int j = 0; g.lit && j < g.height; j += 5)
                for (int i = 0; i < g.width; i += 5) {
                    double x = g.origin[0] + (i + 0.5) * g.extent[0] / g.width, z = g.origin[1] + (j + 0.5) * g.extent[1] / g.height;
                    cu_v3 p = cu_v3_make(x, cu_clouds_ground_height(m[0], x, z), z);
                    double got = g.lit[(size_t)j * (size_t)g.width + (size_t)i];
                    worst = fmax(worst, fabs(got - cu_clouds_shadow_at(m[0], p)));
                    lo = fmin(lo, got);
                }
            CHECK_MSG(worst < 1e-5, "%s: map vs shadow_at: worst %.3g", modes[mi], worst);
            CHECK_MSG(lo < 0.9, "%s: no shadow on the map (darkest %.3f)", modes[mi], lo);
            free(m0.lit);
            free(s0.lit);
            free(s1.lit);
            for (int k = 0; k < 2; k++) {
                cu_clouds_destroy(m[k]);
                cu_world_destroy(w[k]);
            }
            cu_scene_free(&sc);
            cu_jobs_shutdown();
        }
}
