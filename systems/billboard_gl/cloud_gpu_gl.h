/* cloud_gpu_gl.h — the cloud run-time's texture callbacks (cloud_runtime.h cu_clouds_gpu) over
 * engine/gfx: premultiplied RGBA16F layers with mipmaps, R32F shadow maps. GL builds only; shared by
 * the renderer's cloud source (cloud_source.c) and the embedding API (systems/api/gl_api.c).
 *
 * Baked images hold I0·L while the cloud shader multiplies the layers by the sun's irradiance
 * again, so layers are uploaded divided by `irradiance` (RGB, ≥ 0; a zero channel uploads 0).
 * `irradiance` is read at every upload and must outlive the module that uses the table. */
#ifndef CU_CLOUD_GPU_GL_H
#define CU_CLOUD_GPU_GL_H

#include "billboard/cloud_runtime.h"

cu_clouds_gpu cu_clouds_gpu_gl(const double *irradiance);

#endif
