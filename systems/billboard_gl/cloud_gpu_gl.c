/* cloud_gpu_gl.c — see cloud_gpu_gl.h. */
#include "billboard_gl/cloud_gpu_gl.h"

#include "core/image.h"
#include "gfx/gfx.h"

static uint32_t gpu_layer(void *user, const cu_image *img) {
    (void)user;
    return cu_gfx_texture_make_layer(img).id;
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

cu_clouds_gpu cu_clouds_gpu_gl(void) {
    return (cu_clouds_gpu){gpu_layer, gpu_shadow, gpu_shadow_update, gpu_destroy, NULL, gpu_layer_ready};
}
