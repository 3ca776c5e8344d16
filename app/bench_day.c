/* bench_day.c — `cumulus bench day [--seconds S] [--rate DEG_PER_S] [--fps F] [--frames N]
 * [--size WxH] [--relight-angle DEG] [--fade S] [--lead S|-1] [--trace] [--no-gl] [--no-shadows] [--error-table] [--strict] [SCENE]`: the
 * sun moving over a scene (default: the embedded default scene), docs/time_of_day.md.
 * --error-table only measures the error of views lit for a lagging sun (0. below) and exits;
 * --no-shadows runs part 1 without the ground shadow system (what its map rebuilds cost).
 * --lead: how far ahead relights aim (cu_clouds_desc.relight_lead: 0 = measured, the default;
 * -1 = the true sun, no prediction; S seconds). --trace prints each cloud's lag once a second.
 *
 * 1. Run time (no drawing, what a game's update does): the cloud module with the scene's plan,
 *    first bake (cu_clouds_bake_all), then S seconds (default 30) of frames paced by the wall
 *    clock at F per second (default 30): each frame the sun (a great circle through the scene's
 *    sun, toward the zenith, at DEG_PER_S, default 1°/s, of wall time) is set with
 *    cu_clouds_set_sun, then cu_clouds_set_view + cu_world_progress + cu_jobs_dowork(0, 2 ms) +
 *    cu_clouds_quads (what cumulus_update and the quads of cumulus_render do). Printed: frames with
 *    an undrawn cloud (pending, failed, or no lighting drawn), the lighting lag (angle between each
 *    visible cloud's cu_clouds_lit_sun and the true sun: mean and max, degrees), the worst and
 *    median update time. Targets (docs/time_of_day.md): 0 undrawn frames, lag ≤ 3° (goal 1.5°),
 *    update < 8 ms worst.
 * 2. GL frame time (headless EGL), at WxH (default 1280x720): the registered cloud source in the
 *    same scene, blocks of N frames (default 60) with a fixed sun and with the sun moving at
 *    DEG_PER_S of wall time (sky parameters and the module's sun set every frame), alternating
 *    fixed, moving, fixed, moving; median frame time (begin + scene frame + clouds + draw + finish)
 *    of each. Target: moving / fixed ≤ 1.35.
 * Wall clock on a machine that may be shared: the machine and the load average are printed.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "app/bench.h"
#include "app/cli.h"
#include "billboard/cloud_runtime.h"
#include "cloud_bake/bake.h"
#include "core/util.h"
#include "jobs/jobs.h"
#include "plan/plan.h"
#include "scene/scene.h"
#ifdef CUMULUS_HAVE_GL
#include "app/clouds.h"
#endif

static void print_load(const char *when) {
    FILE *f = fopen("/proc/loadavg", "r");
    double l1 = 0;
    if (f) {
        if (fscanf(f, "%lf", &l1) != 1) l1 = 0;
        fclose(f);
    }
    printf("load average (1 min) %s: %.2f\n", when, l1);
}

/* The sun after t seconds: s0 turned toward the zenith along a great circle at rate °/s (past the
 * zenith it goes on down the other side). */
static void sun_path(cu_v3 s0, double rate, double t, double out[3]) {
    cu_v3 up = cu_v3_make(0, 1, 0);
    cu_v3 axis = cu_v3_cross(s0, up);
    if (cu_v3_len(axis) < 1e-9) axis = cu_v3_make(1, 0, 0);
    axis = cu_v3_norm(axis);
    cu_v3 toward = cu_v3_cross(axis, s0); /* s0 rotated 90° toward the zenith */
    double a = rate * t * CU_DEG;
    cu_v3 s = cu_v3_add(cu_v3_scale(s0, cos(a)), cu_v3_scale(toward, sin(a)));
    out[0] = s.x;
    out[1] = s.y;
    out[2] = s.z;
}

static double angle_deg(const double a[3], const double b[3]) {
    cu_v3 x = cu_v3_norm(cu_v3_from(a)), y = cu_v3_norm(cu_v3_from(b));
    return acos(fmax(-1.0, fmin(1.0, cu_v3_dot(x, y)))) / CU_DEG;
}

typedef struct day_opts {
    double seconds, rate, fps, relight_angle, fade, lead;
    int frames, W, H;
    bool no_gl, error_table, no_shadows, trace;
} day_opts;

/* ---- 0. the error of a lagging sun (--error-table) --------------------------------------------
 * For every cloud of the scene: its views (every 4th ring view and the under view, at the scene's
 * settings) lit for the scene's sun S, against the same views lit for S turned by δ = 0.5, 1, 2, 4,
 * 8° along the bench's path (relit from the same grid: cu_cloud_volume_relight). Per δ: the mean
 * over the clouds' views of mean |Δ| of the 8-bit sRGB values of the premultiplied colour (in
 * 1/255), the largest such mean of one view, and the largest |Δ| of one pixel channel (1/255).
 * Also `cumulus report --sun-lag` (app/cmd_report.c), which writes it to sun_lag.md. */
int cu_day_lag_table(const cu_scene *sc, FILE *out) {
    static const double lags[] = {0.5, 1, 2, 4, 8};
    enum { NL = 5 };
    double mean[NL] = {0}, worst_view[NL] = {0}, worst_px[NL] = {0};
    int views = 0, threads = cu_cpu_count(), relights = 0;
    double relight_s = 0;
    cu_bake_timings rt = {0}; /* the relights' stages */
    uint64_t field_hash = 1469598103934665603ull; /* FNV-1a over the relit light fields' bytes */
    cu_v3 s0 = cu_v3_norm(cu_v3_from(sc->sun.direction));
    double t0 = cu_wall_seconds();
    for (int ci = 0; ci < sc->cloud_count; ci++) {
        const cu_cloud_desc *c = &sc->clouds[ci];
        cu_bake_settings s = cu_scene_cloud_bake(sc, ci);
        cu_cloud_volume ref;
        cu_error err = {0};
        if (cu_cloud_volume_load(&ref, c, &s, &sc->sun, threads, cu_app.generic_loop, NULL, &err)) {
            fprintf(out, "error table: cloud '%s': %s\n", c->name, err.msg);
            return -1;
        }
        int nv = 0;
        cu_bake_view v[64];
        for (int i = 0; i < s.views && nv < 63; i += 4)
            if (cu_bake_ring_view(c, ref.radius, &s, i, &v[nv], &err) == 0) nv++;
        if (cu_bake_under_view(c, ref.radius, s.resolution, &v[nv], &err) == 0) nv++;
        cu_image *base = calloc((size_t)nv, sizeof *base);
        for (int k = 0; base && k < nv; k++) cu_bake_view_render(&ref, &v[k], threads, &base[k], NULL, &err);
        for (int l = 0; base && l < NL; l++) {
            cu_sun sun = sc->sun;
            sun_path(s0, lags[l], 1.0, sun.direction);
            cu_cloud_volume cv;
            double tr = cu_wall_seconds();
            if (cu_cloud_volume_relight(&cv, &ref, c, &s, &sun, threads, cu_app.generic_loop, &rt, &err)) continue;
            relight_s += cu_wall_seconds() - tr;
            relights++;
            {
                const cu_light_field *lf = &cv.light;
                size_t nf = (size_t)lf->nx * (size_t)lf->ny * (size_t)lf->nz;
                size_t nvw = (size_t)lf->ms_view_count * (size_t)lf->ms_view_nx * (size_t)lf->ms_view_ny * (size_t)lf->ms_view_nz;
                const float *arr[6] = {lf->direct, lf->ms, lf->ambient, lf->ambient_sky_unit, lf->ambient_ground_unit, lf->ms_view};
                for (int a = 0; a < 6; a++)
                    for (size_t q = 0; arr[a] && q < (a == 5 ? nvw : nf); q++) {
                        uint32_t u;
                        memcpy(&u, &arr[a][q], sizeof u);
                        field_hash = (field_hash ^ u) * 1099511628211ull;
                    }
            }
            for (int k = 0; k < nv; k++) {
                cu_image img = {0};
                if (cu_bake_view_render(&cv, &v[k], threads, &img, NULL, &err)) continue;
                double sum = 0;
                size_t n = (size_t)img.width * (size_t)img.height;
                for (size_t p = 0; p < n; p++)
                    for (int ch = 0; ch < 3; ch++) {
                        float a = base[k].rgba[4 * p + ch], b = img.rgba[4 * p + ch];
                        double d = 255.0 * fabs(cu_srgb_encode(fminf(fmaxf(a, 0), 1)) - cu_srgb_encode(fminf(fmaxf(b, 0), 1)));
                        sum += d;
                        if (d > worst_px[l]) worst_px[l] = d;
                    }
                double vm = sum / (3.0 * (double)n);
                mean[l] += vm;
                if (vm > worst_view[l]) worst_view[l] = vm;
                cu_image_free(&img);
            }
            cu_cloud_volume_unload(&cv);
        }
        views += nv;
        for (int k = 0; base && k < nv; k++) cu_image_free(&base[k]);
        free(base);
        cu_cloud_volume_unload(&ref);
    }
    fprintf(out, "error of views lit for a sun lagging the true one (%d clouds, %d views: every 4th ring view + the under "
           "view of each; 8-bit sRGB of the premultiplied colour; %.1f s):\n", sc->cloud_count, views, cu_wall_seconds() - t0);
    fprintf(out, "  | lag | mean |Δ| (1/255) | worst view's mean |Δ| (1/255) | worst pixel |Δ| (1/255) |\n");
    fprintf(out, "  |---:|---:|---:|---:|\n");
    for (int l = 0; l < NL; l++)
        fprintf(out, "  | %.1f° | %.3f | %.3f | %.0f |\n", lags[l], views ? mean[l] / views : NAN, worst_view[l], worst_px[l]);
    fprintf(out, "  relights (cu_cloud_volume_relight, %d threads): %d, mean %.3f s; light fields' FNV-1a %016llx\n", threads,
           relights, relights ? relight_s / relights : 0.0, (unsigned long long)field_hash);
    if (relights)
        fprintf(out, "    per relight: absorption %.1f ms, multiple scattering %.1f ms, sample volume %.1f ms, rest %.1f ms\n",
               1e3 * rt.absorption / relights, 1e3 * (rt.scattering + rt.pattern) / relights, 1e3 * rt.raycast / relights,
               1e3 * (relight_s - rt.absorption - rt.scattering - rt.pattern - rt.raycast) / relights);
    return 0;
}

/* ---- 1. run time ------------------------------------------------------------------------------ */

static int run_time(const cu_scene *sc, const day_opts *o, bool *met) {
    cu_plan plan = {0};
    cu_error err = {0};
    bool have_plan = cu_plan_make(sc, &(cu_plan_inputs){0}, &plan, &err) == 0;
    if (!have_plan) printf("day bench: no plan (%s): every product\n", err.msg);
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = sc, .plan = have_plan ? &plan : NULL,
                                                          .relight_angle = o->relight_angle, .fade_time = o->fade,
                                                          .relight_lead = o->lead,
                                                          .shadows = o->no_shadows ? CU_CLOUDS_SHADOWS_OFF : 0});
    if (!m) return -1;
    int clouds = cu_clouds_spawn(m);
    cu_v3 eye = cu_v3_from(sc->camera.eye), look = cu_v3_from(sc->camera.look);
    double fov = sc->camera.fov > 0 ? sc->camera.fov : 60;
    cu_clouds_set_view(m, eye, look, fov, 16.0 / 9.0);
    double t0 = cu_wall_seconds();
    bool baked = cu_clouds_bake_all(m, w, 1200);
    printf("first bake: %d clouds in %.1f s (%s), %d bake worker(s)\n", clouds, cu_wall_seconds() - t0, baked ? "all full" : "INCOMPLETE",
           cu_jobs_threads());
    cu_clouds_stats st0 = cu_clouds_query_stats(m);
    cu_v3 s0 = cu_v3_norm(cu_v3_from(sc->sun.direction));
    int nf = (int)ceil(o->seconds * o->fps) + 1;
    double *upd = malloc(sizeof(double) * (size_t)nf), worst_cpu = 0, worst_part[4] = {0}, worst_t = 0;
    if (!upd) return -1;
    cu_clouds_components c = cu_clouds_query_components(m);
    int undrawn_frames = 0, frames = 0;
    double lag_sum = 0, lag_max = 0, lag_all_max = 0, lead_sum = 0, lead_max = 0;
    long lag_n = 0, lead_n = 0;
    double lag_max_t = 0;
    const char *lag_max_cloud = "";
    double start = cu_wall_seconds(), t_prev = 0;
    for (int f = 0; f < nf; f++) {
        cu_bench_sleep(start + f / o->fps - cu_wall_seconds()); /* paced by the wall clock */
        double t = cu_wall_seconds() - start;
        double sun[3];
        sun_path(s0, o->rate, t, sun);
        double u0 = cu_wall_seconds(), c0 = cu_thread_cpu_seconds(), cp[4];
        cu_clouds_set_sun(m, sun);
        cu_clouds_set_view(m, eye, look, fov, 16.0 / 9.0);
        cp[0] = cu_thread_cpu_seconds();
        cu_world_progress(w, t - t_prev);
        cp[1] = cu_thread_cpu_seconds();
        cu_jobs_dowork(0, 0.002);
        cp[2] = cu_thread_cpu_seconds();
        const cu_cloud_quad *q;
        cu_clouds_quads(m, &q);
        cp[3] = cu_thread_cpu_seconds();
        upd[frames++] = 1e3 * (cu_wall_seconds() - u0);
        double cpu_ms = 1e3 * (cp[3] - c0);
        if (cpu_ms > worst_cpu) { /* the worst frame's parts, for where the time goes */
            worst_cpu = cpu_ms;
            worst_part[0] = 1e3 * (cp[0] - c0);
            for (int k = 1; k < 4; k++) worst_part[k] = 1e3 * (cp[k] - cp[k - 1]);
            worst_t = t;
        }
        double lead_s = 0;
        if (cu_clouds_query_aim(m, &lead_s, NULL, NULL)) {
            lead_sum += lead_s;
            lead_n++;
            lead_max = fmax(lead_max, lead_s);
        }
        t_prev = t;
        bool undrawn = false;
        cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {c.views, c.blend}});
        while (cu_iter_next(&it)) {
            const cu_cloud_views_c *v = cu_iter_column(&it, 0);
            const cu_blend_c *b = cu_iter_column(&it, 1);
            for (int i = 0; i < it.count; i++) {
                double lit[3];
                bool drawn = (v[i].state == CU_VIEWS_PREVIEW || v[i].state == CU_VIEWS_FULL) &&
                             cu_clouds_lit_sun(m, it.entities[i], lit);
                if (!drawn) {
                    undrawn = true;
                    continue;
                }
                double a = angle_deg(lit, sun);
                if (a > lag_all_max) lag_all_max = a;
                if (!b[i].visible) continue;
                lag_sum += a;
                lag_n++;
                if (a > lag_max) {
                    lag_max = a;
                    lag_max_t = t;
                    const cu_cloud_c *cc = cu_get(w, it.entities[i], c.cloud);
                    lag_max_cloud = cc ? sc->clouds[cc->scene_index].name : "?";
                }
            }
        }
        undrawn_frames += undrawn;
        if (o->trace && f % (int)fmax(1, round(o->fps)) == 0) { /* once a second: each cloud's lag */
            double lead_s = 0, rate = 0;
            cu_clouds_query_aim(m, &lead_s, &rate, NULL);
            cu_clouds_stats ts = cu_clouds_query_stats(m);
            printf("  trace t %5.1f s  lead %.2f s  rate %.2f°/s  relights %3llu  lag:", t, lead_s, rate,
                   (unsigned long long)(ts.relights - st0.relights));
            cu_iter jt = cu_query_iter(w, &(cu_query_desc){.with = {c.blend}});
            while (cu_iter_next(&jt))
                for (int i = 0; i < jt.count; i++) {
                    double lit[3];
                    const cu_blend_c *b = cu_iter_column(&jt, 0);
                    printf(" %5.1f%s", cu_clouds_lit_sun(m, jt.entities[i], lit) ? angle_deg(lit, sun) : NAN, b[i].visible ? "" : "c");
                }
            printf("\n");
        }
    }
    /* per cloud at the end: its lag and whether it is in view */
    {
        double sun[3];
        sun_path(s0, o->rate, t_prev, sun);
        cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {c.cloud, c.blend}});
        printf("  at the end:");
        while (cu_iter_next(&it)) {
            const cu_cloud_c *cc = cu_iter_column(&it, 0);
            const cu_blend_c *b = cu_iter_column(&it, 1);
            for (int i = 0; i < it.count; i++) {
                double lit[3];
                bool ok = cu_clouds_lit_sun(m, it.entities[i], lit);
                printf(" %s %.1f°%s", sc->clouds[cc[i].scene_index].name, ok ? angle_deg(lit, sun) : NAN, b[i].visible ? "" : " (culled)");
            }
        }
        printf("\n");
    }
    double worst = 0;
    for (int i = 0; i < frames; i++) worst = fmax(worst, upd[i]);
    double med = cu_bench_median(upd, frames);
    cu_clouds_stats st = cu_clouds_query_stats(m);
    double mean = lag_n ? lag_sum / (double)lag_n : NAN;
    printf("sun at %.2f°/s for %.1f s of wall time, %d frames paced at %.0f/s (set_sun every frame), relight angle %.2f°, "
           "fade %.2f s\n",
           o->rate, o->seconds, frames, o->fps, o->relight_angle > 0 ? o->relight_angle : CU_CLOUDS_RELIGHT_ANGLE,
           o->fade > 0 ? o->fade : CU_CLOUDS_FADE_TIME);
    bool m1 = undrawn_frames == 0, m2 = lag_max <= 3.0, m3 = worst < 8.0;
    printf("  frames with an undrawn cloud: %d of %d (target 0: %s)\n", undrawn_frames, frames, m1 ? "met" : "MISSED");
    printf("  lighting lag of the visible clouds: mean %.2f°, max %.2f° (target ≤ 3°: %s; goal 1.5°: %s); "
           "all clouds, culled included: max %.2f°\n",
           mean, lag_max, m2 ? "met" : "MISSED", lag_max <= 1.5 ? "met" : "missed", lag_all_max);
    printf("  the largest lag: %s at t = %.1f s\n", lag_max_cloud, lag_max_t);
    printf("  update (set_sun + set_view + progress + deliveries + quads): median %.3f ms, worst %.3f ms wall (target < 8 ms: "
           "%s), worst %.3f ms of the thread's CPU time (what preemption by other work does not inflate)\n",
           med, worst, m3 ? "met" : "MISSED", worst_cpu);
    printf("  the worst frame's CPU (t = %.1f s): set_sun + set_view %.3f ms, progress %.3f ms, deliveries %.3f ms, "
           "quads %.3f ms\n", worst_t, worst_part[0], worst_part[1], worst_part[2], worst_part[3]);
    printf("  work: %llu relights (light fields from the kept grids), %llu relit views, %llu superseded, "
           "%llu voxelisations after the first bake, %llu edits\n",
           (unsigned long long)(st.relights - st0.relights), (unsigned long long)(st.relit_views - st0.relit_views),
           (unsigned long long)(st.superseded - st0.superseded),
           (unsigned long long)(st.voxelisations - st0.voxelisations), (unsigned long long)(st.edits - st0.edits));
    {
        unsigned long long nr = (unsigned long long)(st.relights - st0.relights);
        printf("  relight (light field from the kept grid, on the bake worker): mean %.3f s over %llu\n",
               nr ? (st.relight_s - st0.relight_s) / (double)nr : 0.0, nr);
    }
    printf("  relights aim ahead (docs/time_of_day.md §4): lead mean %.2f s, max %.2f s over the frames%s\n",
           lead_n ? lead_sum / (double)lead_n : 0, lead_max, o->lead < 0 ? " (--lead -1: the true sun)" : "");
    if (!o->no_shadows)
        printf("  ground shadow map: %llu rebuilds swapped in, each over at most %llu frames (%d caster-texels per frame; "
               "docs/time_of_day.md §8)\n",
               (unsigned long long)(st.shadow_builds - st0.shadow_builds), (unsigned long long)st.shadow_frames_max,
               CU_CLOUDS_SHADOW_BUDGET);
    *met = m1 && m2 && m3;
    free(upd);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    if (have_plan) cu_plan_free(&plan);
    return 0;
}

/* ---- 2. GL frame time ------------------------------------------------------------------------- */

#ifdef CUMULUS_HAVE_GL
static int gl_frames(const cu_scene *sc, const day_opts *o, bool *met) {
    cu_error err = {0};
    cu_gfx_session s;
    if (cu_gfx_session_begin_headless(&s, cu_app_gfx_desc(), &err)) {
        printf("day bench: no GL (%s): no frame times\n", err.msg);
        return 1;
    }
    cu_app_clouds_set_async(false); /* the first bake completes inside the scene's make */
    cu_gfx_scene gs;
    double t0 = cu_wall_seconds();
    if (cu_gfx_scene_make(&gs, sc, cu_app_clouds(), &err)) {
        printf("day bench: %s\n", err.msg);
        cu_gfx_session_end(&s);
        return -1;
    }
    printf("GL scene made (terrain + first bake) in %.1f s on %s\n", cu_wall_seconds() - t0, cu_gfx_query_renderer());
    cu_clouds *m = cu_clouds_source_module(gs.clouds_user);
    for (int i = 0; i < 1000; i++) {
        cu_gfx_frame_begin();
        if (cu_gfx_query_stats().pending_uploads == 0) break;
    }
    cu_target t = cu_gfx_target_make(o->W, o->H);
    const cu_cloud_source *src = cu_app_clouds();
    cu_view_desc v = {.fov = sc->camera.fov, .near_plane = sc->camera.near_plane, .far_plane = sc->camera.far_plane};
    for (int c = 0; c < 3; c++) {
        v.eye[c] = sc->camera.eye[c];
        v.look[c] = sc->camera.look[c];
    }
    cu_v3 s0 = cu_v3_norm(cu_v3_from(sc->sun.direction));
    int n = o->frames;
    double *fixed = malloc(sizeof(double) * 2 * (size_t)n), *moving = malloc(sizeof(double) * 2 * (size_t)n);
    int nfix = 0, nmov = 0, quads_fix = 0, quads_mov = 0;
    double t_moving = 0; /* wall seconds of moving sun so far */
    uint64_t relit0 = m ? cu_clouds_query_stats(m).relit_views : 0;
    for (int block = 0; fixed && moving && block < 4; block++) {
        bool move = block % 2 == 1;
        for (int k = 0; k < n; k++) {
            double f0 = cu_wall_seconds();
            if (move) {
                double sun[3];
                sun_path(s0, o->rate, t_moving, sun);
                memcpy(gs.sun, sun, sizeof gs.sun);
                cu_gfx_sky_params(cu_v3_from(sun), &gs.sky);
                if (m) cu_clouds_set_sun(m, sun);
            }
            cu_gfx_frame_begin();
            cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
            if (src && src->frame) f.cloud_count = src->frame(gs.clouds_user, &v, &f.clouds);
            cu_renderer_draw(t, 0, 0, &f, &err);
            cu_gfx_finish();
            double dt = cu_wall_seconds() - f0;
            if (move) {
                t_moving += dt;
                moving[nmov++] = 1e3 * dt;
                quads_mov += f.cloud_count;
            } else {
                fixed[nfix++] = 1e3 * dt;
                quads_fix += f.cloud_count;
            }
        }
    }
    double mf = cu_bench_median(fixed, nfix), mm = cu_bench_median(moving, nmov);
    bool ok = mm <= 1.35 * mf;
    printf("GL frames at %dx%d (headless), alternating blocks of %d: fixed sun median %.2f ms (%d frames, %.1f clouds "
           "per frame), moving sun (%.2f°/s of wall time, %.1f° in all) median %.2f ms (%d frames, %.1f clouds per "
           "frame, %llu relit views swapped in): moving / fixed = %.2f (target ≤ 1.35: %s)\n",
           o->W, o->H, n, mf, nfix, nfix ? (double)quads_fix / nfix : 0, o->rate, o->rate * t_moving, mm, nmov,
           nmov ? (double)quads_mov / nmov : 0, (unsigned long long)(m ? cu_clouds_query_stats(m).relit_views - relit0 : 0),
           mm / mf, ok ? "met" : "MISSED");
    *met = ok;
    free(fixed);
    free(moving);
    cu_gfx_target_destroy(t);
    cu_gfx_scene_destroy(&gs);
    cu_gfx_session_end(&s);
    return 0;
}
#endif

CU_BENCH(bench_day, "day", "the sun moving 1°/s over the default scene: undrawn frames, lighting lag, update and frame time") {
    day_opts o = {.seconds = 30, .rate = 1, .fps = 30, .frames = 60, .W = 1280, .H = 720};
    const char *scene_path = NULL;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--strict")) continue;
        if (!strcmp(a, "--no-gl")) { o.no_gl = true; continue; }
        if (!strcmp(a, "--error-table")) { o.error_table = true; continue; }
        if (!strcmp(a, "--no-shadows")) { o.no_shadows = true; continue; }
        if (!strcmp(a, "--trace")) { o.trace = true; continue; }
        bool has = i + 1 < argc;
        double *dst = !strcmp(a, "--seconds") ? &o.seconds : !strcmp(a, "--rate") ? &o.rate : !strcmp(a, "--fps") ? &o.fps
                      : !strcmp(a, "--relight-angle") ? &o.relight_angle : !strcmp(a, "--fade") ? &o.fade
                      : !strcmp(a, "--lead") ? &o.lead : NULL;
        if (dst) {
            char *end = NULL;
            double x = has ? strtod(argv[i + 1], &end) : NAN;
            bool pos = dst == &o.lead ? (x == -1 || x >= 0) : dst == &o.relight_angle || dst == &o.fade ? x >= 0 : x > 0;
            if (!has || !end || *end || !isfinite(x) || !pos || (dst == &o.seconds && x > 3600) || (dst == &o.fps && x > 1000)) {
                cu_cli_error("bench day", "%s: expected %s, got '%s'", a,
                             dst == &o.lead ? "0 or more seconds, or -1" : "a positive number", has ? argv[i + 1] : "");
                return 2;
            }
            *dst = x;
            i++;
            continue;
        }
        if (!strcmp(a, "--frames")) {
            char *end = NULL;
            long x = has ? strtol(argv[i + 1], &end, 10) : 0;
            if (!has || !end || *end || x < 1 || x > 10000) {
                cu_cli_error("bench day", "--frames: expected 1..10000, got '%s'", has ? argv[i + 1] : "");
                return 2;
            }
            o.frames = (int)x;
            i++;
            continue;
        }
        if (!strcmp(a, "--size")) {
            if (!has || sscanf(argv[i + 1], "%dx%d", &o.W, &o.H) != 2 || o.W < 16 || o.H < 16 || o.W > 8192 || o.H > 8192) {
                cu_cli_error("bench day", "--size: expected WxH (16..8192), got '%s'", has ? argv[i + 1] : "");
                return 2;
            }
            i++;
            continue;
        }
        if (a[0] == '-') {
            cu_cli_error("bench day", "%s: unknown flag", a);
            return 2;
        }
        scene_path = a;
    }
    cu_scene sc;
    cu_error err = {0};
    cu_status st = scene_path ? cu_scene_load_file(&sc, scene_path, &err) : cu_scene_load_default(&sc, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    cu_bench_print_machine();
    print_load("at the start");
    printf("scene: %s (%d clouds)\n", scene_path ? scene_path : "the embedded default scene", sc.cloud_count);
    if (o.error_table) {
        int e = cu_day_lag_table(&sc, stdout);
        print_load("at the end");
        cu_scene_free(&sc);
        return e ? CU_EXIT_IO : 0;
    }
    bool own = !cu_jobs_valid();
    if (own && cu_jobs_setup(NULL)) {
        cu_scene_free(&sc);
        return CU_EXIT_IO;
    }
    bool met_rt = false, met_gl = true;
    int rc = run_time(&sc, &o, &met_rt);
#ifdef CUMULUS_HAVE_GL
    if (rc == 0 && !o.no_gl) {
        int g = gl_frames(&sc, &o, &met_gl);
        if (g < 0) rc = g;
    }
#endif
    print_load("at the end");
    if (own) cu_jobs_shutdown();
    cu_scene_free(&sc);
    if (rc < 0) return CU_EXIT_IO;
    return strict && !(met_rt && met_gl) ? 1 : 0;
}
