/* render_billboard.c — `cumulus render SCENE --mode billboard`: one frame of the run-time
 * renderer (paper §6), drawn headless through EGL into a framebuffer object: sky, the sunlit
 * terrain and, when a cloud source is registered (baked view textures), the cloud
 * billboards. No clouds are invented here. --float PREFIX writes the clouds alone (premultiplied
 * linear radiance and alpha over a transparent background, docs/contract.md §6.4).
 */
#include <stdio.h>
#include <stdlib.h>

#include "app/cli.h"
#include "app/clouds.h"
#include "app/render.h"
#include "core/image.h"
#include "core/util.h"

CU_RENDER_MODE(render_billboard, "billboard") {
    cu_error err = {0};
    cu_gfx_session sess;
    if (cu_gfx_session_begin_headless(&sess, cu_app_gfx_desc(), &err)) {
        cu_cli_error("render", "billboard: %s", err.msg);
        return CU_EXIT_IO;
    }
    int rc = 0;
    cu_gfx_scene gs;
    cu_status st = cu_gfx_scene_make(&gs, a->scene, cu_app_clouds(), &err);
    if (st) {
        cu_cli_error("render", "billboard: %s", err.msg);
        cu_gfx_session_end(&sess);
        return st;
    }
    cu_target t = cu_gfx_target_make(a->width, a->height);
    if (!t.id) {
        cu_cli_error("render", "--size: cannot make a %dx%d render target", a->width, a->height);
        rc = CU_EXIT_IO;
        goto done;
    }
    cu_view_desc v = {.fov = a->fov, .near_plane = a->scene->camera.near_plane,
                      .far_plane = a->scene->camera.far_plane};
    for (int k = 0; k < 3; k++) { v.eye[k] = a->eye[k]; v.look[k] = a->look[k]; }
    cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
    const cu_cloud_source *src = cu_app_clouds();
    /* Textures made by the cloud source are queued; upload everything before the one frame. */
    for (int i = 0; i < 1000; i++) {
        cu_gfx_frame_begin();
        if (cu_gfx_query_stats().pending_uploads == 0) break;
    }
    if (src && src->frame) f.cloud_count = src->frame(gs.clouds_user, &v, &f.clouds);
    double t0 = cu_wall_seconds();
    if ((st = cu_renderer_draw(t, 0, 0, &f, &err)) || (st = cu_gfx_screenshot_png(t, 0, 0, a->out, &err))) {
        cu_cli_error("render", "billboard: %s", err.msg);
        rc = st;
        goto done;
    }
    if (a->float_prefix) {
        cu_frame_desc fc = f;
        fc.no_sky = fc.no_terrain = true;
        cu_image img = {0};
        if ((st = cu_renderer_draw(t, 0, 0, &fc, &err)) || (st = cu_gfx_target_read_image(t, &img, &err)) ||
            (st = cu_image_write_pfm_pair(&img, a->float_prefix, &err))) {
            cu_cli_error("render", "--float: %s", err.msg);
            rc = st;
        }
        cu_image_free(&img);
    }
    if (a->json)
        printf("{\"mode\": \"billboard\", \"width\": %d, \"height\": %d, \"clouds\": %d, \"renderer\": \"%s\", "
               "\"terrain_cpu_s\": %.6f, \"frame_s\": %.6f}\n",
               a->width, a->height, f.cloud_count, cu_gfx_query_renderer(),
               gs.terrain_generate_s + gs.terrain_mesh_s, cu_wall_seconds() - t0);
done:
    cu_gfx_target_destroy(t);
    cu_gfx_scene_destroy(&gs);
    cu_gfx_session_end(&sess);
    return rc;
}
