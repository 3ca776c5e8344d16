/* test_plan_gpu.c — the bake plan on the GPU: frames of a pruned scene equal
 * the unpruned ones from every allowed position, within 1/255 (max over every channel of the
 * 8-bit sRGB frame), on an EGL headless context (llvmpipe here).
 *
 * For each plan test scene (assets/scenes/plan_*.json) and the default scene, at small bake
 * settings (8 views, 64 px, 24 voxels, 2 orders), two cloud run-times are made: one following
 * cu_plan_make's plan for a 160×90 frame (cu_clouds_desc.plan: clouds left out, products left
 * out, views at reduced resolutions — supersampled, so a reduced view is a mip level of the
 * full one —, a moved copy drawn with the set it shares, no shadow system when nothing casts a
 * visible shadow) and one baking everything at full resolution (no plan). Both draw through
 * the real renderer (sky, terrain, cloud shadows, billboards) from the same cameras: the corners
 * and the centre of the plan's allowed box, each looking at every cloud and along four
 * horizontal directions and one raised 30°. Every pixel of every pair must agree within 1/255.
 * So that the comparison can fail, frames with clouds on screen are counted (pixels that differ
 * from the same frame drawn without clouds) and must be many, and so are frames drawing a
 * reduced view.
 *
 * The cloud source here is the test's own (cu_cloud_source of frame/gfx_scene.h over
 * cu_clouds_import), so the plan can be handed to the run-time; the shipped source
 * (systems/billboard_gl/cloud_source.c) does the same without a plan.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "frame/gfx_scene.h"
#include "billboard_gl/cloud_gpu_gl.h"
#include "billboard/cloud_runtime.h"
#include "core/util.h"
#include "jobs/jobs.h"
#include "plan/plan.h"
#include "tests/test.h"

#define W 160
#define H 90

/* ---- a cloud source that follows a plan -------------------------------------------------------- */

static const cu_plan *g_plan; /* the plan of the next make (NULL: everything) */

typedef struct src_state {
    cu_world *w;
    cu_clouds *m;
    double irradiance[3];
} src_state;

static void src_destroy(void *user) {
    src_state *s = user;
    if (!s) return;
    cu_clouds_destroy(s->m);
    if (s->w) cu_world_destroy(s->w);
    free(s);
}

static cu_status src_make(void *ctx, const cu_scene *scene, void **user, cu_error *err) {
    (void)ctx;
    src_state *s = calloc(1, sizeof *s);
    *user = NULL;
    if (!s) return CU_EXIT_IO;
    for (int c = 0; c < 3; c++) s->irradiance[c] = scene->sun.irradiance[c];
    s->w = cu_world_make(NULL);
    s->m = s->w ? cu_clouds_import(s->w, &(cu_clouds_desc){.scene = scene, .plan = g_plan,
                                                           .gpu = cu_clouds_gpu_gl()})
                : NULL;
    if (!s->m) {
        src_destroy(s);
        cu_error_set(err, CU_EXIT_IO, "cannot set up the cloud module");
        return CU_EXIT_IO;
    }
    cu_clouds_spawn(s->m);
    cu_clouds_set_observer(s->m, cu_v3_from(scene->camera.eye), cu_v3_from(scene->camera.look));
    if (!cu_clouds_bake_all(s->m, s->w, 300)) {
        src_destroy(s);
        cu_error_set(err, CU_EXIT_IO, "bake incomplete");
        return CU_EXIT_IO;
    }
    *user = s;
    return 0;
}

static int src_frame(void *user, const cu_view_desc *v, const cu_cloud_quad **quads) {
    src_state *s = user;
    cu_clouds_set_view(s->m, cu_v3_from(v->eye), cu_v3_from(v->look), v->fov, (double)W / H);
    cu_world_progress(s->w, 0);
    cu_jobs_dowork(0, 0);
    return cu_clouds_quads(s->m, quads);
}

static bool src_shadow(void *user, cu_texture *tex, double origin[2], double extent[2]) {
    src_state *s = user;
    cu_clouds_shadow_map sm = cu_clouds_query_shadow(s->m);
    if (!sm.texture) return false;
    tex->id = sm.texture;
    memcpy(origin, sm.origin, 2 * sizeof(double));
    memcpy(extent, sm.extent, 2 * sizeof(double));
    return true;
}

static const cu_cloud_source k_source = {.make = src_make, .frame = src_frame, .destroy = src_destroy, .shadow = src_shadow};

/* ---- frames ------------------------------------------------------------------------------------ */

static void upload_all(void) {
    for (int i = 0; i < 1000; i++) {
        cu_gfx_frame_begin();
        if (cu_gfx_query_stats().pending_uploads == 0) break;
    }
}

/* Draw one frame of gs from (eye, look) into px (W·H·4 bytes, 8-bit sRGB); clouds: with them. */
static bool draw(cu_target t, cu_gfx_scene *gs, const cu_scene *s, cu_v3 eye, cu_v3 look, bool clouds, uint8_t *px) {
    cu_view_desc v = {.fov = s->camera.fov > 0 ? s->camera.fov : 60, .near_plane = s->camera.near_plane,
                      .far_plane = s->camera.far_plane};
    v.eye[0] = eye.x; v.eye[1] = eye.y; v.eye[2] = eye.z;
    v.look[0] = look.x; v.look[1] = look.y; v.look[2] = look.z;
    cu_frame_desc f = cu_gfx_scene_frame(gs, &v);
    int n = k_source.frame(gs->clouds_user, &v, &f.clouds);
    f.cloud_count = clouds ? n : 0;
    cu_error err = {0};
    cu_status st = cu_renderer_draw(t, 0, 0, &f, &err);
    if (!st) st = cu_gfx_target_read_rgba8(t, px, &err);
    CHECK_MSG(st == 0, "draw: %s", err.msg);
    return st == 0;
}

static cu_scene load(const char *name) {
    cu_scene s;
    memset(&s, 0, sizeof s);
    cu_error err = {0};
    char p[1024];
    snprintf(p, sizeof p, "%s/assets/scenes/%s", CUMULUS_SOURCE_DIR, name);
    CHECK_MSG(cu_scene_load_file(&s, p, &err) == 0, "%s: %s", name, err.msg);
    s.bake.views = 8;
    s.bake.resolution = 64;
    s.bake.voxels = 24;
    s.bake.orders = 2;
    s.bake.pattern_radius = 2;
    for (int i = 0; i < s.cloud_count; i++) s.clouds[i].has_bake = false;
    return s;
}

typedef struct tally {
    int frames, cloud_frames, reduced_frames, worst;
    long cloud_pixels;
} tally;

/* Does any quad of this frame draw a layer of a cloud whose views the plan reduced? Quads carry no
 * cloud index, so it is told by the quad centre. */
static bool draws_reduced(const cu_plan *p, const cu_scene *s, const cu_cloud_quad *q, int n) {
    for (int k = 0; k < n; k++)
        for (int i = 0; i < s->cloud_count; i++) {
            const cu_plan_cloud *pc = &p->clouds[i];
            int src = pc->source >= 0 ? pc->source : i;
            if (!(p->clouds[src].resolution > 0 && p->clouds[src].resolution < cu_scene_cloud_bake(s, i).resolution)) continue;
            if (fabs(q[k].center[0] - s->clouds[i].position[0]) < 0.5 && fabs(q[k].center[2] - s->clouds[i].position[2]) < 0.5 &&
                fabs(q[k].center[1] - s->clouds[i].position[1]) < 0.5)
                return true;
        }
    return false;
}

static void compare_scene(const char *name, tally *t) {
    cu_scene s = load(name);
    cu_plan p;
    cu_error err = {0};
    CHECK_EQ_INT(cu_plan_make(&s, &(cu_plan_inputs){.width = W, .height = H}, &p, &err), 0);
    int reduced = 0, left_out = 0;
    for (int i = 0; i < p.cloud_count; i++) {
        int src = p.clouds[i].source >= 0 ? p.clouds[i].source : i; /* a shared set: its source's views */
        reduced += p.clouds[i].products && p.clouds[src].resolution > 0 && p.clouds[src].resolution < 64;
        left_out += p.clouds[i].products != CU_PLAN_ALL || p.clouds[i].source >= 0;
    }
    cu_gfx_scene pruned, full;
    g_plan = &p;
    cu_status st = cu_gfx_scene_make(&pruned, &s, &k_source, &err);
    CHECK_MSG(st == 0, "%s: pruned: %s", name, err.msg);
    g_plan = NULL;
    cu_status st2 = cu_gfx_scene_make(&full, &s, &k_source, &err);
    CHECK_MSG(st2 == 0, "%s: full: %s", name, err.msg);
    if (st || st2) {
        if (!st) cu_gfx_scene_destroy(&pruned);
        if (!st2) cu_gfx_scene_destroy(&full);
        cu_plan_free(&p);
        cu_scene_free(&s);
        return;
    }
    upload_all();
    /* pruned and full frames of one view one after the other: each drawn directly (the far-cloud
     * cache would draw the second from the cache, docs/sky_scale.md §5) */
    cu_renderer_set_cloud_cache(&(cu_cloud_cache_desc){.off = true});
    cu_clouds_textures tp = cu_clouds_query_textures(((src_state *)pruned.clouds_user)->m);
    cu_clouds_textures tf = cu_clouds_query_textures(((src_state *)full.clouds_user)->m);
    cu_target tg = cu_gfx_target_make(W, H);
    size_t nb = (size_t)W * H * 4;
    uint8_t *a = malloc(nb), *b = malloc(nb), *c = malloc(nb);
    int frames0 = t->frames, cf0 = t->cloud_frames, rf0 = t->reduced_frames, scene_worst = 0;
    for (int corner = 0; corner < 9 && a && b && c; corner++) {
        cu_v3 eye;
        double *e = &eye.x;
        for (int k = 0; k < 3; k++) {
            double lo = p.cam_min[k], hi = p.cam_max[k];
            e[k] = corner == 8 ? 0.5 * (lo + hi) : ((corner >> k) & 1) ? hi : lo;
        }
        /* an eye under the terrain sees its underside: lift it 2 m above the ground, and leave out a
         * corner that is then above the allowed box (there the box is all underground) */
        double ground = pruned.has_terrain ? cu_heightfield_height(&pruned.hf, eye.x, eye.z) : 0.0;
        if (eye.y < ground + 2) eye.y = ground + 2;
        if (eye.y > p.cam_max[1]) continue;
        int ndir = s.cloud_count + 5;
        for (int d = 0; d < ndir; d++) {
            cu_v3 look;
            if (d < s.cloud_count) {
                look = cu_v3_from(s.clouds[d].position);
                if (cu_v3_len(cu_v3_sub(look, eye)) < 1) continue;
            } else {
                double yaw = (d - s.cloud_count) * 90.0 * CU_DEG, pitch = d == ndir - 1 ? 30 * CU_DEG : 0;
                if (d == ndir - 1) yaw = 45 * CU_DEG;
                look = cu_v3_add(eye, cu_v3_make(cos(pitch) * cos(yaw), sin(pitch), cos(pitch) * sin(yaw)));
            }
            if (!draw(tg, &pruned, &s, eye, look, true, a) || !draw(tg, &full, &s, eye, look, true, b) ||
                !draw(tg, &full, &s, eye, look, false, c))
                continue;
            const cu_cloud_quad *q = NULL;
            cu_view_desc v = {.fov = s.camera.fov, .near_plane = s.camera.near_plane, .far_plane = s.camera.far_plane};
            memcpy(v.eye, &eye.x, sizeof v.eye);
            memcpy(v.look, &look.x, sizeof v.look);
            int nq = k_source.frame(pruned.clouds_user, &v, &q);
            int worst = 0, at = -1;
            long cloud_px = 0;
            for (size_t i = 0; i < nb; i++) {
                int dd = abs((int)a[i] - (int)b[i]);
                if (dd > worst) worst = dd, at = (int)(i / 4);
                if ((i & 3) == 0 && (a[i] != c[i] || a[i + 1] != c[i + 1] || a[i + 2] != c[i + 2])) cloud_px++;
            }
            t->frames++;
            if (cloud_px > 20) {
                t->cloud_frames++;
                t->cloud_pixels += cloud_px;
                if (draws_reduced(&p, &s, q, nq)) t->reduced_frames++;
            }
            if (worst > t->worst) t->worst = worst;
            if (worst > scene_worst) scene_worst = worst;
            CHECK_MSG(worst <= 1, "%s: eye %.0f,%.0f,%.0f look %.0f,%.0f,%.0f: pruned and unpruned frames differ by %d/255 at (%d, %d)",
                      name, eye.x, eye.y, eye.z, look.x, look.y, look.z, worst, at % W, at / W);
            if (getenv("PLAN_GPU_VERBOSE"))
                printf("      %s eye %.0f,%.0f,%.0f look %.0f,%.0f,%.0f: %d quads, %ld cloud pixels, worst %d\n", name, eye.x,
                       eye.y, eye.z, look.x, look.y, look.z, nq, cloud_px, worst);
            if ((worst > 1 || getenv("PLAN_GPU_VERBOSE")) && getenv("PLAN_GPU_DUMP")) {
                /* pruned above unpruned, as a PPM */
                char path[1024];
                snprintf(path, sizeof path, "%s/%s_%d_%d.ppm", cu_test_tmpdir(), name, corner, d);
                FILE *fa = fopen(path, "wb");
                if (fa) {
                    fprintf(fa, "P6\n%d %d\n255\n", W, 2 * H);
                    for (int i = 0; i < W * H; i++) fwrite(a + 4 * i, 1, 3, fa);
                    for (int i = 0; i < W * H; i++) fwrite(b + 4 * i, 1, 3, fa);
                    fclose(fa);
                }
            }
        }
    }
    printf("    %-22s %d clouds (%d reduced, %d with products left out or shared); layers %d vs %d; "
           "%d frames, %d with clouds, %d drawing a reduced view; worst %d/255\n",
           name, s.cloud_count, reduced, left_out, tp.layers, tf.layers, t->frames - frames0, t->cloud_frames - cf0,
           t->reduced_frames - rf0, scene_worst);
    free(a);
    free(b);
    free(c);
    cu_gfx_target_destroy(tg);
    cu_gfx_scene_destroy(&pruned);
    cu_gfx_scene_destroy(&full);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(plan_gpu, pruned_frames_equal_unpruned_ones_from_every_allowed_position) {
    cu_gfx_session sess;
    cu_error err = {0};
    if (cu_gfx_session_begin_headless(&sess, NULL, &err)) {
        CHECK_MSG(false, "headless session: %s", err.msg);
        return;
    }
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 2})) {
        CHECK(0);
        cu_gfx_session_end(&sess);
        return;
    }
    const char *scenes[] = {"plan_low.json",    "plan_distant.json", "plan_far.json", "plan_duplicates.json",
                            "plan_zenith.json", "shadows_off.json",  "default.json"};
    tally t = {0};
    double t0 = cu_wall_seconds();
    for (size_t i = 0; i < sizeof scenes / sizeof *scenes; i++) compare_scene(scenes[i], &t);
    printf("    %d frame pairs (%d with clouds on screen, %ld cloud pixels, %d drawing a reduced view) in %.1f s: worst %d/255\n",
           t.frames, t.cloud_frames, t.cloud_pixels, t.reduced_frames, cu_wall_seconds() - t0, t.worst);
    CHECK(t.frames > 300);
    CHECK(t.cloud_frames > 100);
    CHECK(t.reduced_frames > 10);
    CHECK(t.worst <= 1);
    cu_jobs_shutdown();
    cu_gfx_session_end(&sess);
}
