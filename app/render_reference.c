/* render_reference.c — `cumulus render SCENE --mode reference`: the ground-truth frame (docs/contract.md §3.7,
 * docs/reference.md) from the path tracer of systems/reference.
 *
 * Each cloud is voxelised exactly as the bake does (cu_cloud_voxelize at the cloud's `voxels`, or
 * --voxels), placed at its position with its yaw, with its own β, ω and phase (exact evaluation:
 * the bake's cosine table is an approximation the reference must not share). Flags: --spp N
 * (fixed, or the cap with --target-error), --seed S, --max-order K, --target-error E (relative
 * per-pixel standard error over the mean cloud radiance; see reference.h), --threads T.
 * Output: the PNG is the full frame, the clouds composited ("over", premultiplied) on the
 * Preetham clear sky of systems/terrain/sky.h (no terrain, no sun disk: the reference is about
 * clouds); --float PREFIX writes PREFIX.pfm / PREFIX_alpha.pfm (clouds alone, premultiplied, over
 * a transparent background), PREFIX_stderr.pfm (per-pixel standard error of the radiance, RGB) and
 * PREFIX_alpha_stderr.pfm. Prints spp, error and samples per second (JSON with --json).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"
#include "app/render.h"
#include "cloud_model/cloud_model.h"
#include "core/image.h"
#include "core/util.h"
#include "reference/reference.h"
#include "terrain/sky.h"

static int write_outputs(const cu_render_args *a, const cu_ref_image *ri, cu_v3 sun, cu_error *err) {
    cu_image img = {0};
    cu_status st = cu_image_alloc(&img, ri->width, ri->height);
    if (st) {
        cu_error_set(err, CU_EXIT_IO, "out of memory for the %dx%d frame", ri->width, ri->height);
        return CU_EXIT_IO;
    }
    cu_sky sky;
    cu_sky_setup(&sky, NULL, sun);
    cu_camera cam = cu_camera_look(cu_v3_from(a->eye), cu_v3_from(a->look), a->fov, ri->width, ri->height);
    size_t np = (size_t)ri->width * (size_t)ri->height;
    for (size_t p = 0; p < np; p++) {
        int x = (int)(p % (size_t)ri->width), y = (int)(p / (size_t)ri->width);
        double bg[3];
        cu_sky_radiance(&sky, cu_camera_ray(&cam, x + 0.5, y + 0.5), bg);
        double al = cu_clamp(ri->alpha[p], 0.0, 1.0);
        for (int c = 0; c < 3; c++) img.rgba[p * 4 + (size_t)c] =
            (float)(CU_SKY_DISPLAY_EXPOSURE(&sky) * ri->radiance[p * 3 + (size_t)c] + (1 - al) * bg[c]);
        img.rgba[p * 4 + 3] = 1.0f;
    }
    st = cu_image_write_png(&img, a->out, err);
    if (!st && a->float_prefix) {
        for (size_t p = 0; p < np; p++) {
            for (int c = 0; c < 3; c++) img.rgba[p * 4 + (size_t)c] = ri->radiance[p * 3 + (size_t)c];
            img.rgba[p * 4 + 3] = ri->alpha[p];
        }
        char path[4096];
        st = cu_image_write_pfm_pair(&img, a->float_prefix, err);
        if (!st) {
            snprintf(path, sizeof path, "%s_stderr.pfm", a->float_prefix);
            st = cu_pfm_write(path, ri->width, ri->height, 3, ri->stderr_rgb, err);
        }
        if (!st) {
            snprintf(path, sizeof path, "%s_alpha_stderr.pfm", a->float_prefix);
            st = cu_pfm_write(path, ri->width, ri->height, 1, ri->alpha_stderr, err);
        }
    }
    cu_image_free(&img);
    return st;
}

CU_RENDER_MODE(render_reference, "reference") {
    const cu_scene *sc = a->scene;
    cu_error err = {0};
    int rc = 0;
    int n = sc->cloud_count;
    cu_grid *grids = calloc(n > 0 ? (size_t)n : 1, sizeof(cu_grid));
    cu_ref_cloud_desc *cd = calloc(n > 0 ? (size_t)n : 1, sizeof(cu_ref_cloud_desc));
    cu_ref_scene *rs = NULL;
    cu_ref_image ri = {0};
    if (!grids || !cd) {
        cu_cli_error("render", "reference: out of memory");
        rc = CU_EXIT_IO;
        goto done;
    }
    double t0 = cu_wall_seconds();
    for (int i = 0; i < n; i++) {
        const cu_cloud_desc *c = &sc->clouds[i];
        cu_bake_settings b = cu_scene_cloud_bake(sc, i);
        int voxels = a->voxels > 0 ? a->voxels : b.voxels;
        cu_status st = cu_cloud_voxelize(c, voxels, a->threads, &grids[i], &err);
        if (st) {
            cu_cli_error("render", "reference: cloud '%s': %s", c->name, err.msg);
            rc = st;
            goto done;
        }
        cd[i].grid = &grids[i];
        memcpy(cd[i].position, c->position, sizeof cd[i].position);
        cd[i].yaw = c->yaw;
        cd[i].extinction = c->extinction;
        cd[i].albedo = c->albedo;
        cd[i].phase = b.phase;
    }
    double t_vox = cu_wall_seconds() - t0;
    cu_ref_desc d = {.clouds = cd, .cloud_count = n, .max_order = a->max_order,
                     .ambient_sky = sc->sun.ambient[0], .ambient_ground = sc->sun.ambient[1]};
    memcpy(d.sun_dir, sc->sun.direction, sizeof d.sun_dir);
    memcpy(d.irradiance, sc->sun.irradiance, sizeof d.irradiance);
    cu_status st = cu_ref_scene_make(&rs, &d, &err);
    if (st) {
        cu_cli_error("render", "%s", err.msg);
        rc = st;
        goto done;
    }
    cu_ref_render_desc rd = {.fov = a->fov, .width = a->width, .height = a->height, .spp = a->spp,
                             .target_error = a->target_error, .seed = a->seed, .threads = a->threads,
                             .quiet = a->json};
    memcpy(rd.eye, a->eye, sizeof rd.eye);
    memcpy(rd.look, a->look, sizeof rd.look);
    /* With --target-error, --spp is the cap. cu_render_args cannot tell a given --spp from
     * cmd_render's default of 64, so the default value itself means "no cap" (65536). */
    if (a->target_error > 0 && a->spp == 64) rd.spp = 65536;
    st = cu_ref_render(rs, &rd, &ri, &err);
    if (st) {
        cu_cli_error("render", "%s", err.msg);
        rc = st;
        goto done;
    }
    bool sun_visible;
    cu_v3 sun = cu_ref_sun(rs, &sun_visible);
    st = write_outputs(a, &ri, sun, &err);
    if (st) {
        cu_cli_error("render", "%s", err.msg);
        rc = st;
        goto done;
    }
    int threads = a->threads > 0 ? a->threads : cu_cpu_count();
    if (a->json)
        printf("{\"mode\": \"reference\", \"width\": %d, \"height\": %d, \"spp\": %d, \"passes\": %d, "
               "\"samples\": %lld, \"seconds\": %.3f, \"voxelize_s\": %.3f, \"samples_per_second\": %.0f, "
               "\"threads\": %d, \"rel_rms\": %.6f, \"rel_mean\": %.6f, \"rel_median\": %.6f, \"mean_radiance\": %.6g, "
               "\"cloud_pixels\": %d, \"target_error\": %g, \"target_metric\": \"rel_mean\", \"max_order\": %d, "
               "\"seed\": %llu, \"sun_visible\": %s, \"estimator\": \"mis\", \"background\": \"preetham-sky\"}\n",
               ri.width, ri.height, ri.spp, ri.passes, ri.samples, ri.seconds, t_vox, ri.samples_per_second, threads,
               ri.rel_rms, ri.rel_mean, ri.rel_median, ri.mean_radiance, ri.cloud_pixels, a->target_error, a->max_order,
               (unsigned long long)a->seed, sun_visible ? "true" : "false");
    else
        printf("reference: %dx%d, %d spp in %d passes, %.2f s (%.0f samples/s on %d threads), "
               "rel_mean %.5f, rel_rms %.4f, rel_median %.4f over %d cloud pixels%s\n",
               ri.width, ri.height, ri.spp, ri.passes, ri.seconds, ri.samples_per_second, threads, ri.rel_mean,
               ri.rel_rms, ri.rel_median, ri.cloud_pixels,
               a->target_error > 0 && ri.rel_mean > a->target_error ? " (target not reached: spp cap)" : "");
done:
    cu_ref_image_free(&ri);
    cu_ref_scene_destroy(rs);
    if (grids)
        for (int i = 0; i < n; i++) cu_grid_free(&grids[i]);
    free(grids);
    free(cd);
    return rc;
}
