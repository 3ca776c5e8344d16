/* gl_internal.h — what gl_gfx.c shares with gl_renderer.c: GL objects behind the public handles.
 * Includes GL (libepoxy); only engine/gfx/gl_*.c may include this header. */
#ifndef CU_GL_INTERNAL_H
#define CU_GL_INTERNAL_H

#include <epoxy/gl.h>

#include "gfx/gfx.h"

GLuint cu_gl_texture(cu_texture t);  /* 0 unless VALID; RGBA textures: a GL_TEXTURE_2D_ARRAY (info.slice) */
GLuint cu_gl_program(cu_shader s);   /* 0 unless VALID */
/* Size, mipmaps and the content box of a VALID texture: the texels (x0, y0, x1, y1 inclusive;
 * row 0 = the top row) outside which every texel of level 0 is zero (x0 > x1: all zero; formats
 * other than RGBA: the whole image); for R32F, `ones` marks the CU_GL_ONES_TILE² tiles (row-major,
 * ceil(width / tile) per row) whose texels are all exactly 1.0 (NULL: none known). Returns the GL
 * name, 0 (and *out untouched) unless VALID. */
#define CU_GL_ONES_TILE 16
typedef struct cu_gl_texture_info_t {
    int width, height;
    bool mipmaps;
    int box[4];
    const unsigned char *ones;
    float decode[4]; /* a compact layer's decode (core/texenc.h); (1, 1, 1, 0) otherwise */
    bool array;      /* the GL name is a GL_TEXTURE_2D_ARRAY (every RGBA texture and compact layer) ... */
    int slice;       /* ... and the texture is this slice of it (a layer pool's, docs/sky_scale.md) */
} cu_gl_texture_info_t;
GLuint cu_gl_texture_info(cu_texture t, cu_gl_texture_info_t *out);
#define CU_GL_CHUNK 16 /* cells per chunk side */
#define CU_GL_LODS 5   /* strides 1, 2, 4, 8, 16 */
typedef struct cu_gl_chunk {
    float lo[3], hi[3];                             /* bounds (skirt included) */
    GLsizei first[CU_GL_LODS], count[CU_GL_LODS];   /* index ranges per stride: the cells */
    /* the skirt below each edge (0: −z, 1: +z, 2: −x, 3: +x), per stride; drawn only where the
     * neighbour across the edge is drawn at another stride, is culled, or is missing */
    GLsizei skirt_first[CU_GL_LODS][4], skirt_count[CU_GL_LODS][4];
} cu_gl_chunk;
typedef struct cu_gl_mesh {
    GLuint vao;
    GLsizei index_count;
    bool has_colors;
    const cu_gl_chunk *chunks; /* NULL: draw index_count indices at once */
    int chunk_n;
    GLsizei extra_first, extra_count;
} cu_gl_mesh_info;
bool cu_gl_mesh(cu_mesh m, cu_gl_mesh_info *out);
/* hdr_*: RGBA16F premultiplied linear colour (+ depth); ldr_*: the 8-bit copy, sRGB-encoded
 * bytes, which ldr_color samples raw (the embedding API composites them with texelFetch). With
 * `direct`, the storage is SRGB8_ALPHA8 (ldr_srgb, attached to ldr_fbo with the depth) and
 * ldr_color is an RGBA8 view of it (ARB_texture_view: no copy, no decoding), so an opaque frame
 * can be drawn straight into it with GL_FRAMEBUFFER_SRGB (gl_renderer.c); otherwise ldr_color is
 * a plain RGBA8 texture written only by the present pass and ldr_srgb is 0. */
typedef struct cu_gl_target {
    GLuint hdr_fbo, ldr_fbo, hdr_color, ldr_color, ldr_srgb, depth;
    int width, height;
    bool direct;
} cu_gl_target_info;
bool cu_gl_target(cu_target t, cu_gl_target_info *out);
/* Whether the HDR colour holds the last frame (false after a direct frame): read_image checks it. */
void cu_gl_target_set_hdr_valid(cu_target t, bool valid);
void cu_gl_count_draw(int n); /* draw-call statistics */
void cu_gl_frame_draws_reset(void);

#endif
