/* cloud_gpu_gl.h — the cloud run-time's texture callbacks (cloud_runtime.h cu_clouds_gpu) over
 * engine/gfx: premultiplied RGBA16F layers with mipmaps, R32F shadow maps. GL builds only; shared by
 * the renderer's cloud source (cloud_source.c) and the embedding API (systems/api/gl_api.c).
 *
 * Baked images are per unit I0 (cloud_bake/bake.h cu_bake_hash) and the cloud shader multiplies
 * the layers by the sun's RGB irradiance of the frame, so a tint or a dimmer sun changes no layer. */
#ifndef CU_CLOUD_GPU_GL_H
#define CU_CLOUD_GPU_GL_H

#include "billboard/cloud_runtime.h"

cu_clouds_gpu cu_clouds_gpu_gl(void);

#endif
