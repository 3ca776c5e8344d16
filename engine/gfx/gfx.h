/* gfx.h — the GPU resource layer: meshes, textures, shaders, render targets (OpenGL 3.3 core).
 *
 * Shape (after sokol_gfx): cu_gfx_setup/shutdown around a current GL context (any: EGL headless
 * or the GLFW window, see platform/platform.h); resources are made and destroyed through typed
 * handles (one-field structs: pool slot in the low 16 bits, generation in the high 16; 0 is
 * invalid), so a destroyed or stale handle is detected and rejected, never dereferenced.
 * Zero in a desc means default; cu_gfx_query_desc returns the resolved values.
 *
 * Texture uploads are budgeted: cu_gfx_texture_make copies the pixels and returns a PENDING
 * handle at once; cu_gfx_frame_begin uploads queued textures in FIFO order while the bytes
 * uploaded this frame stay within desc.upload_budget (default 16 MiB); the rest wait for the next
 * frame. A single texture larger than the whole budget is uploaded alone in a frame that has
 * uploaded nothing else (otherwise it could never go). The renderer skips textures that are not
 * VALID yet, so a frame never stalls on a large bake.
 *
 * Cloud layers are premultiplied linear colour (docs/contract.md §1.4: PNGs are straight sRGB; the runtime
 * converts): cu_gfx_texture_make_layer takes a cu_image (already premultiplied linear floats)
 * and stores RGBA16F, so bilinear filtering and mipmaps average premultiplied values and cannot
 * make dark or bright halos at cloud edges; 16-bit floats keep the dark end of linear colour
 * that 8 bits would band.
 *
 * Only engine/gfx/gl_*.c include GL; this header does not.
 */
#ifndef CU_GFX_H
#define CU_GFX_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/image.h"
#include "core/log.h"
#include "core/texenc.h"

typedef struct cu_mesh { uint32_t id; } cu_mesh;
typedef struct cu_texture { uint32_t id; } cu_texture;
typedef struct cu_shader { uint32_t id; } cu_shader;
typedef struct cu_target { uint32_t id; } cu_target;

typedef enum cu_res_state {
    CU_RES_INVALID = 0, /* no such resource (0 handle, destroyed, stale generation) */
    CU_RES_PENDING = 1, /* made, waiting for its upload */
    CU_RES_VALID = 2,
    CU_RES_FAILED = 3,
} cu_res_state;

typedef struct cu_gfx_desc {
    size_t upload_budget;   /* texture bytes uploaded per frame; 0: 16 MiB */
    const char *assets_dir; /* the folder holding shaders/; NULL: core/util.h cu_assets_dir's default */
    int max_textures;       /* 0: 4096 (pool size) */
    bool hdr_always;        /* the HDR + present path even where direct sRGB frames are possible
                             * (for comparisons; `cumulus` sets it for CUMULUS_GFX_DIRECT=0) */
} cu_gfx_desc;

/* Needs a current GL context of version >= 3.3 core. Fails (CU_EXIT_IO) with a message otherwise. */
cu_status cu_gfx_setup(const cu_gfx_desc *desc, cu_error *err);
void cu_gfx_shutdown(void);
cu_gfx_desc cu_gfx_query_desc(void);
const char *cu_gfx_query_renderer(void); /* GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)" */
bool cu_gfx_query_reversed_z(void);      /* glClipControl available: reversed-Z depth in use */

/* Wait until the GPU has finished every command so far (benchmarks). */
void cu_gfx_finish(void);

/* ---- frame and upload budget ---- */
/* Start a frame: run queued texture uploads within the budget. */
void cu_gfx_frame_begin(void);
typedef struct cu_gfx_stats {
    uint64_t frame;            /* frames begun */
    size_t frame_upload_bytes; /* uploaded in the current frame */
    int frame_uploads;
    int pending_uploads;       /* still queued */
    size_t pending_bytes;
    int live_textures, live_meshes;
    int draw_calls;            /* in the last drawn frame */
    /* layer pools (docs/sky_scale.md "Layer pools"): arrays, their slices allocated and in use, and
     * their GPU bytes: every allocated slice (pool_bytes), of which not in use (pool_spare_bytes).
     * A texture's own bytes (cu_gfx_texture_bytes) are those of its slice. */
    int pool_arrays, pool_slices, pool_slices_used;
    size_t pool_bytes, pool_spare_bytes;
} cu_gfx_stats;
cu_gfx_stats cu_gfx_query_stats(void);
/* Layer pools on (default) or off (every compact layer an array of one slice: the cloud pass then
 * batches only quads sharing their textures, as before pools; tests compare the two). Affects the
 * uploads after the call; returns the previous setting. */
bool cu_gfx_set_layer_pools(bool on);

/* ---- meshes: triangles, positions + normals (+ optional linear albedo colours), 3 floats each,
 * 32-bit indices; uploaded at once (geometry is made at load time, not streamed) ---- */
typedef struct cu_mesh_desc {
    const float *positions, *normals;
    const float *colors; /* NULL: albedo 0.18 grey */
    int vertex_count;
    const uint32_t *indices;
    int index_count;
    /* Height-field grids: vertex (ix, iz) is ix + grid_n·iz for the first grid_n² vertices, and the
     * first grid_index_count indices are the grid's triangles. The renderer then draws the grid in
     * chunks with distance-based level of detail and frustum culling; the indices after
     * grid_index_count (e.g. a far skirt) are drawn as given. grid_n - 1 must be a multiple of 16. */
    int grid_n, grid_index_count;
} cu_mesh_desc;
cu_mesh cu_gfx_mesh_make(const cu_mesh_desc *desc);
void cu_gfx_mesh_destroy(cu_mesh m);
cu_res_state cu_gfx_mesh_state(cu_mesh m);

/* ---- textures ---- */
typedef enum cu_pixel_format {
    CU_PIXEL_DEFAULT = 0, /* RGBA8 */
    CU_PIXEL_RGBA8,       /* 8-bit unorm, values used as they are (linear) */
    CU_PIXEL_SRGB8A8,     /* 8-bit sRGB colour + linear alpha, decoded to linear on sampling */
    CU_PIXEL_RGBA16F,     /* data: 4 floats per texel (converted to half on upload) */
    CU_PIXEL_RGBA32F,     /* data: 4 floats per texel */
    CU_PIXEL_R32F,        /* data: 1 float per texel */
    CU_PIXEL_R8,          /* data: 1 byte per texel */
} cu_pixel_format;

typedef struct cu_texture_desc {
    int width, height;
    cu_pixel_format format;
    bool mipmaps;          /* build the chain after upload; trilinear filtering */
    bool repeat;           /* wrap instead of clamp-to-edge */
    bool nearest;          /* nearest filtering instead of (bi/tri)linear */
    const void *data;      /* row 0 = the image's top row (t = 0); copied by make. NULL: zeros */
} cu_texture_desc;

/* Returns a PENDING handle (the upload is queued) or 0 when the desc is bad or the pool is full. */
cu_texture cu_gfx_texture_make(const cu_texture_desc *desc);
/* A premultiplied linear cloud layer from a cu_image (RGBA16F, mipmapped, clamped). */
cu_texture cu_gfx_texture_make_layer(const cu_image *img);
/* A compact cloud layer (core/texenc.h, docs/sky_scale.md §1): levels first .. of e, so the
 * texture's level 0 is e's level `first` (a distant cloud keeps only the levels it samples). Its
 * decode goes to cloud.frag with the texture. Bytes: those levels, exactly. Not updatable. */
cu_texture cu_gfx_texture_make_encoded(const cu_texenc *e, int first);
/* Replace the pixels (same size and format): queued like a make; the old pixels stay until then. */
bool cu_gfx_texture_update(cu_texture t, const void *data);
void cu_gfx_texture_destroy(cu_texture t); /* invalidates the handle; a queued upload is dropped */
cu_res_state cu_gfx_texture_state(cu_texture t);
/* Upload t's queued pixels now instead of at the next cu_gfx_frame_begin (counted in this frame's
 * upload bytes): a texture that replaces one on show (a trimmed layer, docs/sky_scale.md §2) is
 * drawable at once. Returns whether t is valid afterwards. */
bool cu_gfx_texture_flush(cu_texture t);
size_t cu_gfx_texture_bytes(cu_texture t); /* upload size, 0 for an invalid handle */

/* ---- shaders: NAME.vert + NAME.frag from ASSETS/shaders; `#include "x.glsl"` lines are expanded ---- */
cu_shader cu_gfx_shader_load(const char *name, cu_error *err);
/* A variant of the same file pair: `#define D 1` for each space-separated name D in `defines`
 * (letters, digits, '_') follows the #version line of both stages; reloads keep the defines. */
cu_shader cu_gfx_shader_load_variant(const char *name, const char *defines, cu_error *err);
void cu_gfx_shader_destroy(cu_shader s);
/* Re-read and recompile every shader; a shader that fails keeps its last good program (the error
 * is logged). Returns how many were replaced; each replaced shader's version is bumped. */
int cu_gfx_shader_reload_all(void);
uint32_t cu_gfx_shader_version(cu_shader s); /* 0 for an invalid handle */
const char *cu_gfx_assets_dir(void);

/* ---- render targets: HDR colour (RGBA16F, premultiplied linear) + float depth, and an sRGB 8-bit
 * copy for screenshots (drawn directly by cu_renderer for opaque frames, else written by its
 * present pass; renderer.h) ---- */
cu_target cu_gfx_target_make(int width, int height);
void cu_gfx_target_destroy(cu_target t);
bool cu_gfx_target_size(cu_target t, int *width, int *height);
/* The height of the tallest render target alive (a window's frame is drawn through one), 0 = none:
 * what a frame can be at most (mip trimming, docs/sky_scale.md §2). */
int cu_gfx_target_height_max(void);
/* Read back the 8-bit sRGB image (straight RGBA, row 0 on top): w*h*4 bytes. */
cu_status cu_gfx_target_read_rgba8(cu_target t, uint8_t *out, cu_error *err);
/* Read back the HDR colour (premultiplied linear RGBA floats, row 0 on top) into img (allocated).
 * CU_EXIT_IO when the last frame was a direct one (renderer.h), which did not draw the HDR colour. */
cu_status cu_gfx_target_read_image(cu_target t, cu_image *img, cu_error *err);
/* Screenshot as PNG: of a target (its sRGB copy), or, with a 0 target, of the window's back buffer
 * (call before swapping) of size w×h. */
cu_status cu_gfx_screenshot_png(cu_target t, int w, int h, const char *path, cu_error *err);

#endif
