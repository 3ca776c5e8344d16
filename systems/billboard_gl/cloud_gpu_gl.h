/* cloud_gpu_gl.h — the cloud run-time's texture callbacks (cloud_runtime.h cu_clouds_gpu) over
 * engine/gfx: premultiplied layers with mipmaps (RGBA16F, or a compact block-compressed form,
 * docs/sky_scale.md §1), R32F shadow maps. GL builds only; shared by the renderer's cloud source
 * (cloud_source.c) and the embedding API (systems/api/gl_api.c).
 *
 * Baked images are per unit I0 (cloud_bake/bake.h cu_bake_hash) and the cloud shader multiplies
 * the layers by the sun's RGB irradiance of the frame, so a tint or a dimmer sun changes no layer. */
#ifndef CU_CLOUD_GPU_GL_H
#define CU_CLOUD_GPU_GL_H

#include "billboard/cloud_runtime.h"

/* RGBA16F layers (cu_gfx_texture_make_layer). */
cu_clouds_gpu cu_clouds_gpu_gl(void);

/* Layers in the scene's runtime.texture_format (cu_texture_format); cfg must outlive the module.
 * With `cache`, compact layers are stored encoded in that disk cache, keyed by the content of
 * the layer (the image as uploaded, its format and CU_TEXENC_VERSION), so a later run uploads
 * them without encoding (docs/sky_scale.md §3). */
typedef struct cu_clouds_gl_layers {
    int format;                  /* cu_texture_format */
    bool split;                  /* the layers hold sun, sky, ground light in R, G, B (sun.ambient_layout split) */
    struct cu_disk_cache *cache; /* optional: encoded layers (assets/disk_cache.h) */
    uint64_t encoded, cache_hits; /* layers encoded here, layers taken from the cache */
    /* mip trimming (docs/sky_scale.md §2): keep every compact layer's encoded levels on the CPU
     * (kept_bytes), so that the module can remake its texture with only the coarser levels a
     * distant cloud samples and bring the finer ones back when it comes near (layer_remake).
     * A kept copy goes with its texture. RGBA16F layers are never trimmed. */
    bool trim;
    bool encode_on_main; /* encode on the main thread when a layer is made (no layer_prepare: the
                            former path, for benchmarks); default: on the job worker that baked it */
    struct cu_clouds_gl_kept *kept; /* internal: texture id → encoded layer */
    int kept_count, kept_cap;
    uint64_t kept_bytes;
} cu_clouds_gl_layers;
cu_clouds_gpu cu_clouds_gpu_gl_layers(const cu_clouds_gl_layers *cfg);
/* The texenc format (core/texenc.h) of a cu_texture_format; 0 for RGBA16F. */
int cu_clouds_texenc_format(int texture_format);
/* GPU bytes of one layer of w × h texels in format (with its mip chain). */
uint64_t cu_clouds_layer_gpu_bytes(int texture_format, int w, int h);

#endif
