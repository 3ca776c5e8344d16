/* render_volume.c — `cumulus render --mode volume` (docs/contract.md §6.2): one frame ray cast through every
 * cloud's voxel volume from any camera (paper §5.3's projection, but from the game camera
 * instead of the baked observers). It is the exact picture the billboards approximate.
 *
 * Each cloud is voxelised and lit once (cloud_bake/bake.h: cu_cloud_volume_load), then every
 * pixel's world ray is moved into each cloud's object space (position, yaw) and traced. Clouds
 * are composited front to back in order of their centre's distance from the eye, premultiplied
 * "over"; a ray skips clouds whose bounding sphere it misses. Background: the analytic sky of
 * systems/terrain/sky.h (Preetham), no terrain and no sun disk in this mode. --float PREFIX
 * writes the clouds alone (premultiplied radiance and alpha over transparent black).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"
#include "app/render.h"
#include "cloud_bake/bake.h"
#include "core/image.h"
#include "core/util.h"
#include "terrain/sky.h"

typedef struct vol_ctx {
    const cu_cloud_volume *cv;
    const int *order;
    int n;
    const cu_camera *cam;
    const cu_sky *sky;
    cu_image *clouds, *frame;
    const double *irradiance; /* the sun's I0: the cloud volumes trace per unit I0 */
} vol_ctx;

/* Does the ray eye + t·d (t > 0) come within r of c? */
static bool ray_hits_sphere(cu_v3 eye, cu_v3 d, cu_v3 c, double r) {
    cu_v3 oc = cu_v3_sub(c, eye);
    double t = cu_v3_dot(oc, d);
    double dist2 = cu_v3_dot(oc, oc) - t * t;
    if (dist2 > r * r) return false;
    return t > 0 || cu_v3_dot(oc, oc) <= r * r;
}

static void vol_row(void *vctx, int y, int thread) {
    (void)thread;
    vol_ctx *c = vctx;
    const cu_camera *cam = c->cam;
    for (int x = 0; x < cam->width; x++) {
        cu_v3 d = cu_camera_ray(cam, x + 0.5, y + 0.5);
        double rgb[3] = {0, 0, 0}, a = 0;
        for (int k = 0; k < c->n && a < 0.9999; k++) {
            const cu_cloud_volume *cv = &c->cv[c->order[k]];
            if (!ray_hits_sphere(cam->eye, d, cv->position, cv->radius + 2.0 * cv->grid.voxel)) continue;
            cu_ray_result r;
            cu_cloud_volume_trace(cv, cam->eye, d, &r);
            for (int ch = 0; ch < 3; ch++) rgb[ch] += (1.0 - a) * r.radiance * c->irradiance[ch];
            a += (1.0 - a) * r.alpha;
        }
        size_t i = ((size_t)y * (size_t)cam->width + (size_t)x) * 4;
        double sky[3];
        cu_sky_radiance(c->sky, d, sky);
        for (int ch = 0; ch < 3; ch++) {
            c->clouds->rgba[i + (size_t)ch] = (float)rgb[ch];
            c->frame->rgba[i + (size_t)ch] = (float)(CU_SKY_DISPLAY_EXPOSURE(c->sky) * rgb[ch] + (1.0 - a) * sky[ch]);
        }
        c->clouds->rgba[i + 3] = (float)a;
        c->frame->rgba[i + 3] = 1.0f;
    }
}

static const cu_cloud_volume *g_sort_cv;
static cu_v3 g_sort_eye;
static int by_distance(const void *pa, const void *pb) {
    int a = *(const int *)pa, b = *(const int *)pb;
    double da = cu_v3_len(cu_v3_sub(g_sort_cv[a].position, g_sort_eye));
    double db = cu_v3_len(cu_v3_sub(g_sort_cv[b].position, g_sort_eye));
    if (da != db) return da < db ? -1 : 1;
    return a - b; /* stable: equal distances keep scene order */
}

CU_RENDER_MODE(render_volume, "volume") {
    cu_scene *sc = a->scene;
    double t0 = cu_wall_seconds();
    int n = sc->cloud_count;
    cu_cloud_volume *cv = calloc((size_t)(n > 0 ? n : 1), sizeof *cv);
    int *order = calloc((size_t)(n > 0 ? n : 1), sizeof *order);
    cu_image clouds = {0}, frame = {0};
    cu_error err = {0};
    cu_status st = 0;
    int loaded = 0;
    if (!cv || !order) {
        cu_cli_error("render", "out of memory");
        st = CU_EXIT_IO;
        goto done;
    }
    cu_bake_timings tim = {0};
    for (int i = 0; i < n; i++, loaded++) {
        cu_bake_settings s = cu_scene_cloud_bake(sc, i);
        if (a->voxels > 0) s.voxels = a->voxels;
        if (a->orders > 0) s.orders = a->orders;
        if (!(s.ray_step > 0)) s.ray_step = 0.5;
        cu_v3 eye = cu_v3_from(a->eye); /* bake.ms_phase views: tallied toward this camera */
        cu_sun sun = sc->sun; /* the traced rays carry the scene's ambient light mixed in */
        sun.ambient_layout = CU_AMBIENT_MIXED;
        st = cu_cloud_volume_load_toward(&cv[i], &sc->clouds[i], &s, &sun, &eye, 1, a->threads, cu_app.generic_loop,
                                         &tim, &err);
        if (st) {
            cu_cli_error("render", "%s", err.msg);
            goto done;
        }
        order[i] = i;
    }
    double t1 = cu_wall_seconds();
    cu_camera cam = cu_camera_look(cu_v3_from(a->eye), cu_v3_from(a->look), a->fov, a->width, a->height);
    for (int i = 0; i < n; i++) cu_cloud_volume_aim(&cv[i], cam.eye, cam.fwd, a->threads); /* bake.ms_phase flux */
    g_sort_cv = cv;
    g_sort_eye = cam.eye;
    qsort(order, (size_t)n, sizeof *order, by_distance);
    cu_sky sky;
    cu_sky_setup(&sky, NULL, cu_v3_from(sc->sun.direction));
    if (cu_image_alloc(&clouds, a->width, a->height) || cu_image_alloc(&frame, a->width, a->height)) {
        cu_cli_error("render", "out of memory for a %dx%d frame", a->width, a->height);
        st = CU_EXIT_IO;
        goto done;
    }
    vol_ctx ctx = {cv, order, n, &cam, &sky, &clouds, &frame, sc->sun.irradiance};
    cu_parallel_for(a->height, a->threads, vol_row, &ctx);
    double t2 = cu_wall_seconds();
    st = cu_image_write_png(&frame, a->out, &err);
    if (!st && a->float_prefix) st = cu_image_write_pfm_pair(&clouds, a->float_prefix, &err);
    if (st) {
        cu_cli_error("render", "%s", err.msg);
        goto done;
    }
    if (a->json)
        printf("{\"mode\": \"volume\", \"clouds\": %d, \"width\": %d, \"height\": %d, \"seconds\": {\"prepare\": %.6f, "
               "\"generator\": %.6f, \"pattern\": %.6f, \"absorption\": %.6f, \"scattering\": %.6f, \"raycast\": %.6f, "
               "\"total\": %.6f}}\n",
               n, a->width, a->height, t1 - t0, tim.generator, tim.pattern, tim.absorption, tim.scattering, t2 - t1,
               cu_wall_seconds() - t0);
done:
    for (int i = 0; i < loaded; i++) cu_cloud_volume_unload(&cv[i]);
    free(cv);
    free(order);
    cu_image_free(&clouds);
    cu_image_free(&frame);
    return st;
}
