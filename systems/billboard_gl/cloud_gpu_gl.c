/* cloud_gpu_gl.c — see cloud_gpu_gl.h. */
#include "billboard_gl/cloud_gpu_gl.h"

#include "core/image.h"
#include "gfx/gfx.h"

static uint32_t gpu_layer(void *user, const cu_image *img) {
    const double *ir = user;
    if (ir[0] == 1 && ir[1] == 1 && ir[2] == 1) return cu_gfx_texture_make_layer(img).id;
    cu_image tmp = {0};
    if (cu_image_alloc(&tmp, img->width, img->height)) return 0;
    size_t n = (size_t)img->width * (size_t)img->height;
    for (size_t p = 0; p < n; p++) {
        for (size_t c = 0; c < 3; c++)
            tmp.rgba[4 * p + c] = ir[c] > 0 ? (float)(img->rgba[4 * p + c] / ir[c]) : 0.0f;
        tmp.rgba[4 * p + 3] = img->rgba[4 * p + 3];
    }
    uint32_t id = cu_gfx_texture_make_layer(&tmp).id;
    cu_image_free(&tmp);
    return id;
}

static uint32_t gpu_shadow(void *user, const float *lit, int w, int h) {
    (void)user;
    return cu_gfx_texture_make(&(cu_texture_desc){.width = w, .height = h, .format = CU_PIXEL_R32F, .data = lit}).id;
}

static bool gpu_shadow_update(void *user, uint32_t id, const float *lit) {
    (void)user;
    return cu_gfx_texture_update((cu_texture){id}, lit);
}

static void gpu_destroy(void *user, uint32_t id) {
    (void)user;
    cu_gfx_texture_destroy((cu_texture){id});
}

/* A layer is drawn once engine/gfx has uploaded it (cu_gfx_frame_begin, under its byte budget). */
static bool gpu_layer_ready(void *user, uint32_t id) {
    (void)user;
    return cu_gfx_texture_state((cu_texture){id}) == CU_RES_VALID;
}

cu_clouds_gpu cu_clouds_gpu_gl(const double *irradiance) {
    return (cu_clouds_gpu){gpu_layer, gpu_shadow, gpu_shadow_update, gpu_destroy, (void *)irradiance, gpu_layer_ready};
}
