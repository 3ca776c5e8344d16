/* play_host_gl.c — the playthrough host over the headless renderer (play_host_gl.h). */
#include "playthrough_gl/play_host_gl.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "frame/gfx_scene.h"
#include "core/util.h"
#include "jobs/jobs.h"

struct cu_play_gl {
    cu_gfx_session sess;
    bool jobs_mine;      /* this host started the job system */
    cu_gfx_scene gs;
    bool gs_up;
    cu_scene scene;
    bool scene_up;
    cu_target target;
    int w, h;
    int frames;
    int clouds_drawn, layers_pending;
    double coverage, luminance, cloud_radiance;
    bool have_clouds_layer;
    cu_view_desc last_view;
    bool have_view;
    bool has_clouds;        /* cu_play_gl_desc.clouds was given */
    cu_cloud_source clouds; /* its copy */
    cu_gfx_desc gfx;
};

static const cu_cloud_source *source(const cu_play_gl *g) { return g->has_clouds ? &g->clouds : NULL; }

static cu_status gl_load(void *u, const cu_scene *s, cu_error *err) {
    cu_play_gl *g = u;
    if (!cu_reflect_copy(&cu_type_scene, &g->scene, s)) {
        cu_error_set(err, CU_EXIT_IO, "play: out of memory");
        return CU_EXIT_IO;
    }
    g->scene_up = true;
    cu_status st = cu_gfx_scene_make(&g->gs, &g->scene, source(g), err);
    if (st) return st;
    g->gs_up = true;
    return 0;
}

static cu_status remake_clouds(cu_play_gl *g, cu_error *err) {
    const cu_cloud_source *src = source(g);
    if (!src) return 0;
    if (src->destroy && g->gs.clouds_user) src->destroy(g->gs.clouds_user);
    g->gs.clouds_user = NULL;
    if (src->make) return src->make(src->ctx, &g->scene, &g->gs.clouds_user, err);
    return 0;
}

static cu_status gl_apply(void *u, const cu_play_script *s, const cu_play_step *st, cu_error *err) {
    cu_play_gl *g = u;
    double irr[3];
    memcpy(irr, g->scene.sun.irradiance, sizeof irr);
    cu_status rc = cu_play_apply_action(&g->scene, s, st, err);
    if (rc) return rc;
    if (st->kind == CU_PLAY_SUN) {
        memcpy(g->gs.sun, g->scene.sun.direction, sizeof g->gs.sun);
        memcpy(g->gs.irradiance, g->scene.sun.irradiance, sizeof g->gs.irradiance);
        cu_gfx_sky_params(cu_v3_from(g->scene.sun.direction), &g->gs.sky);
        if (!g->scene.cloud_count) return 0;
        /* a new direction relights the running clouds (docs/time_of_day.md); a new irradiance
         * changes the baked images (docs/contract.md §3): the clouds are made again */
        const cu_cloud_source *src = source(g);
        bool same_irr = memcmp(irr, g->scene.sun.irradiance, sizeof irr) == 0;
        if (same_irr && src && src->set_sun && g->gs.clouds_user) {
            src->set_sun(g->gs.clouds_user, g->scene.sun.direction);
            return 0;
        }
        return remake_clouds(g, err);
    }
    return remake_clouds(g, err);
}

static cu_status gl_step(void *u, double dt, cu_error *err) {
    (void)u;
    (void)dt;
    (void)err;
    if (cu_jobs_valid()) cu_jobs_dowork(0, 0); /* finished bakes are applied at this one point */
    cu_gfx_frame_begin();                        /* texture uploads within the budget */
    return 0;
}

static int count_quads(cu_play_gl *g, const cu_view_desc *v, const cu_cloud_quad **quads) {
    const cu_cloud_source *src = source(g);
    *quads = NULL;
    if (!src || !src->frame) return 0;
    int n = src->frame(g->gs.clouds_user, v, quads);
    int pend = 0;
    for (int i = 0; i < n; i++)
        for (int k = 0; k < CU_CLOUD_LAYERS; k++)
            if ((*quads)[i].weights[k] > 0 && cu_gfx_texture_state((*quads)[i].layers[k]) != CU_RES_VALID) pend++;
    g->layers_pending = pend;
    return n;
}

static cu_status gl_render(void *u, const cu_play_view *pv, cu_play_frame *f, cu_error *err) {
    cu_play_gl *g = u;
    if (!g->target.id || g->w != pv->width || g->h != pv->height) {
        if (g->target.id) cu_gfx_target_destroy(g->target);
        g->target = cu_gfx_target_make(pv->width, pv->height);
        if (!g->target.id) {
            cu_error_set(err, CU_EXIT_IO, "play: cannot make a %dx%d render target", pv->width, pv->height);
            return CU_EXIT_IO;
        }
        g->w = pv->width;
        g->h = pv->height;
    }
    cu_view_desc v = {.fov = pv->fov, .near_plane = g->scene.camera.near_plane, .far_plane = g->scene.camera.far_plane};
    memcpy(v.eye, pv->eye, sizeof v.eye);
    memcpy(v.look, pv->look, sizeof v.look);
    g->last_view = v;
    g->have_view = true;
    /* the source progresses first, so the frame's shadow hook sees this frame's casters */
    const cu_cloud_quad *quads = NULL;
    int nq = count_quads(g, &v, &quads);
    cu_frame_desc fd = cu_gfx_scene_frame(&g->gs, &v);
    fd.clouds = quads;
    fd.cloud_count = nq;
    g->clouds_drawn = fd.cloud_count;
    cu_status st = cu_renderer_draw(g->target, 0, 0, &fd, err);
    if (!st) st = cu_gfx_target_read_rgba8(g->target, f->rgba8, err);
    if (st) return st;
    double lum = 0;
    size_t np = (size_t)pv->width * (size_t)pv->height;
    for (size_t i = 0; i < np; i++)
        lum += 0.2126 * f->rgba8[4 * i] + 0.7152 * f->rgba8[4 * i + 1] + 0.0722 * f->rgba8[4 * i + 2];
    g->luminance = np ? lum / (255.0 * (double)np) : 0;
    g->have_clouds_layer = false;
    if (f->want_clouds) {
        cu_frame_desc fc = fd;
        fc.no_sky = fc.no_terrain = true;
        cu_image img = {0};
        st = cu_renderer_draw(g->target, 0, 0, &fc, err);
        if (!st) st = cu_gfx_target_read_image(g->target, &img, err);
        if (!st && (img.width != f->clouds.width || img.height != f->clouds.height)) {
            cu_error_set(err, CU_EXIT_IO, "play: the clouds layer came back %dx%d", img.width, img.height);
            st = CU_EXIT_IO;
        }
        if (!st) {
            memcpy(f->clouds.rgba, img.rgba, np * 4 * sizeof(float));
            size_t cov = 0;
            double rad = 0, alpha = 0;
            for (size_t i = 0; i < np; i++) {
                const float *q = img.rgba + 4 * i;
                if (!(q[3] > 1.0f / 255.0f)) continue;
                cov++;
                rad += 0.2126 * q[0] + 0.7152 * q[1] + 0.0722 * q[2]; /* premultiplied */
                alpha += q[3];
            }
            g->cloud_radiance = alpha > 0 ? rad / alpha : 0; /* alpha-weighted mean of the straight radiance */
            g->coverage = np ? (double)cov / (double)np : 0;
            g->have_clouds_layer = true;
        }
        cu_image_free(&img);
        if (st) return st;
    }
    g->frames++;
    return 0;
}

static int gl_pending(void *u) {
    cu_play_gl *g = u;
    const cu_cloud_source *src = source(g);
    if (!src) return -1;
    int n = cu_gfx_query_stats().pending_uploads;
    if (g->have_view) { /* also lets the source progress (dispatch the next bakes) */
        const cu_cloud_quad *q;
        count_quads(g, &g->last_view, &q);
        n += g->layers_pending;
    }
    if (src->pending) n += src->pending(g->gs.clouds_user);
    else n += cu_jobs_valid() ? cu_jobs_outstanding() : 0; /* best effort without the source's count */
    return n;
}

static int gl_metric(void *u, const char *name, double *v) {
    cu_play_gl *g = u;
    bool clouds = source(g) != NULL;
    cu_gfx_stats gst = cu_gfx_query_stats();
    if (!strcmp(name, "clouds_drawn")) {
        if (!clouds) return CU_PLAY_METRIC_UNAVAILABLE;
        *v = g->clouds_drawn;
    } else if (!strcmp(name, "clouds_undrawn") || !strcmp(name, "lighting_lag")) {
        /* docs/time_of_day.md: clouds with nothing to draw; the largest angle (degrees) between a
         * visible cloud's drawn lighting and the sun */
        const cu_cloud_source *src = source(g);
        int undrawn = 0;
        double lag = 0;
        if (!src || !src->lighting || !g->gs.clouds_user || !src->lighting(g->gs.clouds_user, &undrawn, &lag))
            return CU_PLAY_METRIC_UNAVAILABLE;
        *v = name[0] == 'c' ? undrawn : lag;
    } else if (!strcmp(name, "cloud_count")) {
        *v = g->scene.cloud_count;
    } else if (!strcmp(name, "bakes_pending")) {
        int p = gl_pending(g);
        if (p < 0) return CU_PLAY_METRIC_UNAVAILABLE;
        *v = p;
    } else if (!strcmp(name, "cloud_coverage")) {
        if (!clouds || !g->have_clouds_layer) return CU_PLAY_METRIC_UNAVAILABLE;
        *v = g->coverage;
    } else if (!strcmp(name, "cloud_radiance")) {
        if (!clouds || !g->have_clouds_layer) return CU_PLAY_METRIC_UNAVAILABLE;
        *v = g->cloud_radiance;
    } else if (!strcmp(name, "mean_luminance")) {
        *v = g->luminance;
    } else if (!strcmp(name, "draw_calls")) {
        *v = gst.draw_calls;
    } else if (!strcmp(name, "live_textures")) {
        *v = gst.live_textures;
    } else if (!strcmp(name, "pending_uploads")) {
        *v = gst.pending_uploads;
    } else if (!strcmp(name, "frames")) {
        *v = g->frames;
    } else if (!strcmp(name, "terrain_cpu_ms")) {
        *v = (g->gs.terrain_generate_s + g->gs.terrain_mesh_s) * 1e3;
    } else if (!strcmp(name, "jobs_outstanding")) {
        *v = cu_jobs_valid() ? cu_jobs_outstanding() : 0;
    } else {
        return CU_PLAY_METRIC_UNKNOWN;
    }
    return CU_PLAY_METRIC_OK;
}

static bool gl_avail(void *u, char *why, size_t cap) {
    const cu_play_gl *g = u;
    if (source(g)) return true;
    snprintf(why, cap, "no cloud source was given to the host (cu_play_gl_desc.clouds: the cloud runtime "
                       "is not wired into this build), so no cloud is drawn");
    return false;
}

static void gl_unload(void *u) {
    cu_play_gl *g = u;
    if (g->target.id) cu_gfx_target_destroy(g->target);
    g->target.id = 0;
    if (g->gs_up) cu_gfx_scene_destroy(&g->gs);
    g->gs_up = false;
    if (g->scene_up) cu_scene_free(&g->scene);
    g->scene_up = false;
    g->have_view = false;
}

cu_status cu_play_gl_make(const cu_play_gl_desc *d, cu_play_host *host, cu_play_gl **out, cu_error *err) {
    *out = NULL;
    cu_play_gl *g = calloc(1, sizeof *g);
    if (!g) {
        cu_error_set(err, CU_EXIT_IO, "play: out of memory");
        return CU_EXIT_IO;
    }
    if (!cu_jobs_valid()) {
        if (cu_jobs_setup(&(cu_jobs_desc){.threads = d ? d->threads : 0})) {
            free(g);
            cu_error_set(err, CU_EXIT_IO, "play: cannot start the job system");
            return CU_EXIT_IO;
        }
        g->jobs_mine = true;
    }
    if (d && d->clouds) {
        g->has_clouds = true;
        g->clouds = *d->clouds;
    }
    if (d && d->gfx) g->gfx = *d->gfx;
    cu_status st = cu_gfx_session_begin_headless(&g->sess, &g->gfx, err);
    if (st) {
        if (g->jobs_mine) cu_jobs_shutdown();
        free(g);
        return st;
    }
    *host = (cu_play_host){.user = g, .name = "gl", .load = gl_load, .apply = gl_apply, .step = gl_step,
                           .render = gl_render, .metric = gl_metric, .bakes_pending = gl_pending,
                           .clouds_available = gl_avail, .unload = gl_unload};
    *out = g;
    return 0;
}

void cu_play_gl_destroy(cu_play_gl *g) {
    if (!g) return;
    gl_unload(g);
    cu_gfx_session_end(&g->sess);
    if (g->jobs_mine) cu_jobs_shutdown();
    free(g);
}

const char *cu_play_gl_renderer(const cu_play_gl *g) {
    (void)g;
    return cu_gfx_query_renderer();
}
