/* gl_internal.h — what gl_gfx.c shares with gl_renderer.c: GL objects behind the public handles.
 * Includes GL (libepoxy); only engine/gfx/gl_*.c may include this header. */
#ifndef CU_GL_INTERNAL_H
#define CU_GL_INTERNAL_H

#include <epoxy/gl.h>

#include "gfx/gfx.h"

GLuint cu_gl_texture(cu_texture t);  /* 0 unless VALID */
GLuint cu_gl_program(cu_shader s);   /* 0 unless VALID */
#define CU_GL_CHUNK 16 /* cells per chunk side */
#define CU_GL_LODS 5   /* strides 1, 2, 4, 8, 16 */
typedef struct cu_gl_chunk {
    float lo[3], hi[3];                             /* bounds (skirt included) */
    GLsizei first[CU_GL_LODS], count[CU_GL_LODS];   /* index ranges per stride */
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
typedef struct cu_gl_target { GLuint hdr_fbo, ldr_fbo, hdr_color, ldr_color, depth; int width, height; } cu_gl_target_info;
bool cu_gl_target(cu_target t, cu_gl_target_info *out);
void cu_gl_count_draw(int n); /* draw-call statistics */
void cu_gl_frame_draws_reset(void);

#endif
