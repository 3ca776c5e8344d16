/* gl_renderer.c — the frame (renderer.h): sky, sunlit terrain with its cloud-shadow hook, the
 * cloud billboards of paper §6.2–6.3 (docs/contract.md §5) composited back to front with premultiplied
 * "over", and the present pass. The same code draws in the GLFW window and in EGL headless.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/cmath.h"
#include "core/util.h"
#include "gfx/gl_internal.h"
#include "gfx/renderer.h"

#define TAG "GFX"

/* a camera: position, axes, half field (tangent), aspect, planes */
typedef struct view_basis { cu_v3 eye, right, up, fwd; double tan_half, aspect, near_p, far_p; } view_basis;

/* One depth slice of the far-cloud cache (docs/sky_scale.md §5): a contiguous range of the
 * back-to-front order drawn from the eye of the frame that made it, reprojected as the plane at
 * view depth 1/inv_d of its camera (a homography for the eye's translation since). */
#define CACHE_SLICES 4
typedef struct cache_slice {
    GLuint color;               /* premultiplied RGBA16F, cache_tw × cache_th */
    view_basis b;               /* its camera: the eye and axes it was made from, a wider field, near = its plane */
    double inv_d;               /* 1 / the depth of the plane it is reprojected as */
    double box[4];              /* its content, texture coordinates u0 v0 u1 v1 */
    unsigned char *tiles;       /* cache_ntx × cache_nty: tiles of CACHE_TILE² pixels with content */
    size_t tiles_cap;
    struct cache_quad *quads;   /* its quads as drawn, in order */
    size_t quads_cap;
    int n, uses;
    bool still;                 /* made while the camera stood still */
    /* this frame: the sorted quads [at, end) it stands for, its reprojection and composite plane */
    int at, end;
    double M[9], plane;
} cache_slice;

typedef struct renderer_state {
    bool live;
    cu_shader sky, terrain, cloud, present, sky_lut;
    cu_shader cloud_under, terrain_lit; /* variants: + the under view's fetch; no shadow fetch */
    cu_shader cloud_fade;               /* variant: a cross-fade of every layer (renderer.h) */
    GLuint bilinear;           /* sampler object: level 0 only, for wholly magnified quads */
    bool exact_only;           /* cu_renderer_set_shortcuts(false) */
    GLuint lut_tex, lut_fbo;   /* the sky LUT (sky.glsl) */
    bool lut_ok;
    cu_sky_params lut_sky;     /* what the LUT holds */
    float lut_sun[3];
    GLuint empty_vao;          /* for full-screen triangles */
    GLuint sky_vao, sky_ebo;   /* the sky grid's triangles (vertices come from gl_VertexID) */
    GLuint quad_vao, quad_vbo, inst_vbo;
    GLuint stream_vbo;         /* draw_quads' instances: the drawn quads with their layers' slices */
    float *stream;
    int *order_drawn;          /* per stream instance: its index in the sorted order */
    size_t stream_cap, stream_vbo_cap, drawn_cap;
    size_t inst_cap;           /* instances the buffer holds */
    GLuint white, clear;       /* 1×1 fallback textures: all-lit shadow, transparent layer (an array) */
    cu_target window_target;   /* internal target for window frames */
    float *inst;               /* CPU staging of instance data */
    size_t inst_host_cap;
    struct sort_item { float d2; int i; } *order;
    GLsizei *md_count;         /* glMultiDrawElements arrays */
    const void **md_first;
    size_t md_cap, md_cap2;
    signed char *chunk_lod;    /* per chunk this frame: stride index, −1 culled */
    struct sort_item *vis;     /* visible chunks, sorted near to far */
    size_t lod_cap, vis_cap;
    int chunks_drawn, lit_chunks;
    long tris_drawn;
    size_t order_cap;
    unsigned char *quad_flags; /* per sorted quad this frame: QUAD_* */
    int (*quad_box)[4];        /* per sorted quad with QUAD_SCISSOR: x, y, w, h in pixels */
    double *quad_area;         /* per sorted quad: the pixels of its box it shades (the cache's cost model) */
    size_t flags_cap, box_cap, area_cap;
    cu_renderer_cloud_stats cstats;
    /* the far-cloud cache (draw_clouds): depth slices of the back-to-front order */
    cu_shader cache_terrain, cache_comp, near_depth_copy;
    cu_cloud_cache_desc cache_desc;
    GLuint cache_fbo, cache_depth; /* shared by the slices: the depth is needed only while one is drawn */
    int cache_tw, cache_th;     /* its textures */
    bool cache_direct, cache_rz, cache_made, cache_unused;
    uint32_t cache_target;
    float cache_irr[3], cache_exposure;
    double cache_amb[7]; /* the split ambient light the cache was drawn with: on/off, sky, ground */
    int cache_fw, cache_fh;     /* the frame it was made for: size, projection */
    double cache_frame_tan[4];
    double cache_tx, cache_ty;  /* the slices' half field, tangents */
    struct cache_slice cache_s[CACHE_SLICES];
    int cache_ns, cache_fails;  /* slices held (farthest first) */
    long frame_no, cache_next_build;
    double cache_nf;            /* the near planes' factor for slices made this frame (cache_near) */
    int cache_ntx, cache_nty;
    GLuint near_fbo, near_color, near_depth; /* the magnified near quads' low-resolution target (draw_near) */
    int near_w, near_h;
    unsigned char *near_tiles; /* the frame's CACHE_TILE² tiles a low-resolution run's boxes touch */
    size_t near_tiles_cap;
    bool prev_ok, prev_still;   /* the previous frame's camera: the speed and turn of the last frame */
    uint32_t prev_target;
    int prev_w, prev_h;
    view_basis prev_b;
} renderer_state;

static renderer_state r;
static void cache_release(void);
static void near_release(void);

#define INST_FLOATS 16 /* + under_rotation, the layers' cross-fade */
/* draw_quads' instance stream: centre + under rotation, half size + yaw + tilt, weights, the box
 * shaded (pixels), fades, slices, slices faded out, decodes (4 × 4), decodes faded out (4 × 4) */
#define STREAM_FLOATS 60
#define LUT_W 256 /* sky LUT: 1.4° per texel in azimuth */
#define LUT_H 128
#define LUT_UNIT 3 /* centre 3, half w/h + yaw + tilt 4, weights 4 */
#define SKY_GX 64 /* sky grid cells: 20 px at 1280×720 */
#define SKY_GY 36

/* a 1×1 texture; array: a GL_TEXTURE_2D_ARRAY of one slice (the cloud pass's layers are arrays) */
static GLuint tex1x1(const uint8_t rgba[4], bool array) {
    GLenum tg = array ? GL_TEXTURE_2D_ARRAY : GL_TEXTURE_2D;
    GLuint t;
    glGenTextures(1, &t);
    glBindTexture(tg, t);
    if (array) glTexImage3D(tg, 0, GL_RGBA8, 1, 1, 1, 0, GL_RGBA, GL_UNSIGNED_BYTE, rgba);
    else glTexImage2D(tg, 0, GL_RGBA8, 1, 1, 0, GL_RGBA, GL_UNSIGNED_BYTE, rgba);
    glTexParameteri(tg, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(tg, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(tg, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(tg, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glBindTexture(tg, 0);
    return t;
}

cu_status cu_renderer_setup(cu_error *err) {
    if (r.live) return 0;
    memset(&r, 0, sizeof r);
    const char *names[11] = {"sky", "terrain", "cloud", "present", "sky_lut", "cloud", "terrain", "cloud",
                             "cloud_cache", "cloud_cache", "cloud_cache"};
    const char *defines[11] = {NULL, NULL, NULL, NULL, NULL, "CU_UNDER_VIEW", "CU_NO_SHADOW", "CU_FADE",
                               "CU_CACHE_TERRAIN", NULL, "CU_CACHE_DEPTH_COPY"};
    cu_shader *slots[11] = {&r.sky, &r.terrain, &r.cloud, &r.present, &r.sky_lut, &r.cloud_under, &r.terrain_lit,
                            &r.cloud_fade, &r.cache_terrain, &r.cache_comp, &r.near_depth_copy};
    for (int i = 0; i < 11; i++) {
        *slots[i] = cu_gfx_shader_load_variant(names[i], defines[i], err);
        if (!slots[i]->id) {
            for (int k = 0; k < i; k++) cu_gfx_shader_destroy(*slots[k]);
            return err->status ? err->status : CU_EXIT_IO;
        }
    }
    glGenVertexArrays(1, &r.empty_vao);
    /* the sky grid: (SKY_GX+1)·(SKY_GY+1) vertices, indexed so each is shaded about once */
    {
        static uint16_t sky_idx[SKY_GX * SKY_GY * 6];
        int k = 0;
        for (int y = 0; y < SKY_GY; y++)
            for (int x = 0; x < SKY_GX; x++) {
                uint16_t a = (uint16_t)(x + (SKY_GX + 1) * y), b = (uint16_t)(a + 1);
                uint16_t c = (uint16_t)(a + SKY_GX + 1), d = (uint16_t)(c + 1);
                sky_idx[k++] = a; sky_idx[k++] = b; sky_idx[k++] = c;
                sky_idx[k++] = b; sky_idx[k++] = d; sky_idx[k++] = c;
            }
        glGenVertexArrays(1, &r.sky_vao);
        glBindVertexArray(r.sky_vao);
        glGenBuffers(1, &r.sky_ebo);
        glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, r.sky_ebo);
        glBufferData(GL_ELEMENT_ARRAY_BUFFER, sizeof sky_idx, sky_idx, GL_STATIC_DRAW);
        glBindVertexArray(0);
    }
    static const float corners[8] = {-1, -1, 1, -1, -1, 1, 1, 1};
    glGenVertexArrays(1, &r.quad_vao);
    glBindVertexArray(r.quad_vao);
    glGenBuffers(1, &r.quad_vbo);
    glBindBuffer(GL_ARRAY_BUFFER, r.quad_vbo);
    glBufferData(GL_ARRAY_BUFFER, sizeof corners, corners, GL_STATIC_DRAW);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 0, NULL);
    glGenBuffers(1, &r.inst_vbo);
    glGenBuffers(1, &r.stream_vbo);
    glBindBuffer(GL_ARRAY_BUFFER, r.stream_vbo);
    for (GLuint a = 1; a < 16; a++) { /* pointers set per draw (draw_quads) */
        glEnableVertexAttribArray(a);
        glVertexAttribDivisor(a, 1);
    }
    glBindVertexArray(0);
    glGenSamplers(1, &r.bilinear);
    glSamplerParameteri(r.bilinear, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glSamplerParameteri(r.bilinear, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glSamplerParameteri(r.bilinear, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glSamplerParameteri(r.bilinear, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glGenTextures(1, &r.lut_tex);
    glBindTexture(GL_TEXTURE_2D, r.lut_tex);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA16F, LUT_W, LUT_H, 0, GL_RGBA, GL_FLOAT, NULL);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glBindTexture(GL_TEXTURE_2D, 0);
    glGenFramebuffers(1, &r.lut_fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, r.lut_fbo);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, r.lut_tex, 0);
    GLenum fst = glCheckFramebufferStatus(GL_FRAMEBUFFER);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    if (fst != GL_FRAMEBUFFER_COMPLETE) {
        cu_error_set(err, CU_EXIT_IO, "GFX: sky LUT framebuffer incomplete (0x%x)", (unsigned)fst);
        r.live = true;
        cu_renderer_shutdown();
        return CU_EXIT_IO;
    }
    r.white = tex1x1((const uint8_t[4]){255, 255, 255, 255}, false);
    r.clear = tex1x1((const uint8_t[4]){0, 0, 0, 0}, true);
    r.live = true;
    return 0;
}

void cu_renderer_shutdown(void) {
    if (!r.live) return;
    cu_gfx_shader_destroy(r.sky);
    cu_gfx_shader_destroy(r.terrain);
    cu_gfx_shader_destroy(r.cloud);
    cu_gfx_shader_destroy(r.cloud_under);
    cu_gfx_shader_destroy(r.cloud_fade);
    cu_gfx_shader_destroy(r.terrain_lit);
    cu_gfx_shader_destroy(r.cache_terrain);
    cu_gfx_shader_destroy(r.cache_comp);
    cu_gfx_shader_destroy(r.near_depth_copy);
    cache_release();
    near_release();
    free(r.near_tiles);
    r.near_tiles = NULL;
    r.near_tiles_cap = 0;
    for (int k = 0; k < CACHE_SLICES; k++) {
        free(r.cache_s[k].tiles);
        free(r.cache_s[k].quads);
    }
    glDeleteSamplers(1, &r.bilinear);
    cu_gfx_shader_destroy(r.present);
    cu_gfx_shader_destroy(r.sky_lut);
    glDeleteFramebuffers(1, &r.lut_fbo);
    glDeleteTextures(1, &r.lut_tex);
    cu_gfx_target_destroy(r.window_target);
    glDeleteVertexArrays(1, &r.empty_vao);
    glDeleteVertexArrays(1, &r.sky_vao);
    glDeleteBuffers(1, &r.sky_ebo);
    glDeleteVertexArrays(1, &r.quad_vao);
    glDeleteBuffers(1, &r.quad_vbo);
    glDeleteBuffers(1, &r.inst_vbo);
    glDeleteBuffers(1, &r.stream_vbo);
    free(r.stream);
    free(r.order_drawn);
    GLuint t[2] = {r.white, r.clear};
    glDeleteTextures(2, t);
    free(r.inst);
    free(r.order);
    free(r.md_count);
    free(r.md_first);
    free(r.chunk_lod);
    free(r.vis);
    free(r.quad_flags);
    free(r.quad_box);
    free(r.quad_area);
    memset(&r, 0, sizeof r);
}

/* ---------------------------------------------------------------- camera */


static view_basis make_basis(const cu_view_desc *v, int w, int h) {
    double fov = v->fov > 0 ? v->fov : 60.0;
    cu_camera c = cu_camera_look(cu_v3_from(v->eye), cu_v3_from(v->look), fov, w, h);
    view_basis b = {c.eye, c.right, c.up, c.fwd, c.tan_half_fov, c.aspect,
                    v->near_plane > 0 ? v->near_plane : 0.5, v->far_plane > 0 ? v->far_plane : 200000.0};
    if (b.far_p <= b.near_p) b.far_p = b.near_p * 2;
    return b;
}

/* Projection × rotation (no translation: geometry is drawn relative to the eye). Column-major. */
static void basis_view_proj(const view_basis *b, bool reversed_z, float out[16]) {
    double f = 1.0 / b->tan_half, n = b->near_p, F = b->far_p;
    double P[16] = {0};
    P[0] = f / b->aspect;
    P[5] = f;
    if (reversed_z) { /* z_ndc in [0,1]: near → 1, far → 0 */
        P[10] = n / (F - n);
        P[14] = F * n / (F - n);
    } else {
        P[10] = -(F + n) / (F - n);
        P[14] = -2.0 * F * n / (F - n);
    }
    P[11] = -1.0;
    /* view rotation: rows right, up, -fwd */
    double V[16] = {b->right.x, b->up.x, -b->fwd.x, 0, b->right.y, b->up.y, -b->fwd.y, 0,
                    b->right.z, b->up.z, -b->fwd.z, 0, 0, 0, 0, 1};
    for (int col = 0; col < 4; col++)
        for (int row = 0; row < 4; row++) {
            double s = 0;
            for (int k = 0; k < 4; k++) s += P[k * 4 + row] * V[col * 4 + k];
            out[col * 4 + row] = (float)s;
        }
}

void cu_renderer_last_terrain(int *chunks, long *triangles) {
    if (chunks) *chunks = r.chunks_drawn;
    if (triangles) *triangles = r.tris_drawn;
}

int cu_renderer_last_lit_chunks(void) { return r.lit_chunks; }

void cu_renderer_view_proj(const cu_view_desc *v, int w, int h, bool reversed_z, float out[16]) {
    view_basis b = make_basis(v, w, h);
    basis_view_proj(&b, reversed_z, out);
}

/* ---------------------------------------------------------------- passes */

static void set3(GLuint p, const char *name, double x, double y, double z) {
    glUniform3f(glGetUniformLocation(p, name), (float)x, (float)y, (float)z);
}

static void set_sky(GLuint p, const cu_sky_params *s) {
    glUniform1i(glGetUniformLocation(p, "u_sky_valid"), s->valid ? 1 : 0);
    if (!s->valid) return;
    glUniform1fv(glGetUniformLocation(p, "u_sky_perez"), 15, &s->perez[0][0]);
    glUniform3fv(glGetUniformLocation(p, "u_sky_zenith"), 1, s->zenith);
    glUniform3fv(glGetUniformLocation(p, "u_sky_norm"), 1, s->norm);
    glUniform3fv(glGetUniformLocation(p, "u_sky_sun_eval"), 1, s->sun_eval);
    glUniform1f(glGetUniformLocation(p, "u_sky_scale"), s->scale);
    glUniform3fv(glGetUniformLocation(p, "u_sky_sh"), 9, &s->sh[0][0]);
    glUniform1f(glGetUniformLocation(p, "u_sky_ambient_scale"), s->ambient_scale);
}

/* Re-render the sky LUT when the sky or the sun changed. */
static void update_sky_lut(const cu_sky_params *sky, cu_v3 sun) {
    float sf[3] = {(float)sun.x, (float)sun.y, (float)sun.z};
    if (r.lut_ok && !memcmp(&r.lut_sky, sky, sizeof *sky) && !memcmp(r.lut_sun, sf, sizeof sf)) return;
    glBindFramebuffer(GL_FRAMEBUFFER, r.lut_fbo);
    glViewport(0, 0, LUT_W, LUT_H);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_BLEND);
    GLuint p = cu_gl_program(r.sky_lut);
    glUseProgram(p);
    set_sky(p, sky);
    set3(p, "u_sun", sun.x, sun.y, sun.z);
    glBindVertexArray(r.empty_vao);
    glDrawArrays(GL_TRIANGLES, 0, 3);
    cu_gl_count_draw(1);
    r.lut_sky = *sky;
    memcpy(r.lut_sun, sf, sizeof sf);
    r.lut_ok = true;
}

static void bind_sky_lut(GLuint p) {
    glActiveTexture(GL_TEXTURE0 + LUT_UNIT);
    glBindTexture(GL_TEXTURE_2D, r.lut_tex);
    glActiveTexture(GL_TEXTURE0);
    glUniform1i(glGetUniformLocation(p, "u_sky_lut"), LUT_UNIT);
}

/* Level of detail: stride 1 up to CHUNK_LOD_NEAR chunk sizes from the eye, doubling with every
 * doubling of the distance, at most stride 4 (CHUNK_LOD_MAX). llvmpipe's vertex stage (single
 * threaded, ~0.3 µs per triangle here whatever the shader) makes triangles the terrain's cost,
 * so the near range is 2 chunk sizes (a cell then spans at most ~1/32 rad, 20 px at 1280×720,
 * 60°). The cap keeps far hills (the rim of the field, 8 km out on the default scene) at
 * stride 4 instead of 8 (500 m cells, whose facets showed on far silhouettes); on the default
 * view it costs 13 104 triangles instead of 11 432 with a cap at 8. */
#define CHUNK_LOD_NEAR 2.0
#define CHUNK_LOD_MAX 2 /* stride index: stride 4 */

static int cmp_near_first(const void *a, const void *b) {
    float da = ((const struct sort_item *)a)->d2, db = ((const struct sort_item *)b)->d2;
    if (da != db) return da < db ? -1 : 1;
    int ia = ((const struct sort_item *)a)->i, ib = ((const struct sort_item *)b)->i;
    return (ia > ib) - (ia < ib);
}

/* Grid meshes: cull chunks whose bounds lie outside one side plane of the frustum (or wholly
 * behind the eye), pick each visible chunk's stride by distance, and draw them near to far (so
 * early depth rejection spares the fragments of hidden hills) in one glMultiDrawElements. A
 * chunk's edge skirt, which hides the crack to a neighbour of another stride, is drawn only
 * where the neighbour has another stride, is culled or is missing (the field's border, where the
 * far skirt meets full-resolution vertices). */
/* What the terrain needs to know of the cloud-shadow map to skip its fetch where it is all ones. */
typedef struct shadow_lookup {
    bool all_lit;              /* no map: every chunk takes the program without the fetch */
    double origin[2], extent[2];
    cu_gl_texture_info_t tex;  /* tex.ones: the map's all-ones tiles (NULL: fetch everywhere) */
} shadow_lookup;

/* Whether every shadow-map texel the chunk's pixels can filter from is exactly 1.0: its (x, z)
 * bounds mapped to texels as terrain.vert does (uv = (xz − origin) / extent), one texel more on
 * each side for the bilinear footprint and rounding, clamped like the sampler (clamp to edge). */
static bool lit_chunk(const cu_gl_chunk *c, const shadow_lookup *sl) {
    if (sl->all_lit) return true;
    const cu_gl_texture_info_t *t = &sl->tex;
    if (!t->ones) return false;
    double lo[2] = {c->lo[0], c->lo[2]}, hi[2] = {c->hi[0], c->hi[2]};
    int size[2] = {t->width, t->height}, a[2], z[2];
    for (int k = 0; k < 2; k++) {
        double t0 = (lo[k] - sl->origin[k]) / sl->extent[k] * size[k] - 0.5;
        double t1 = (hi[k] - sl->origin[k]) / sl->extent[k] * size[k] - 0.5;
        a[k] = (int)fmax(fmin(floor(t0) - 1, size[k] - 1), 0);
        z[k] = (int)fmax(fmin(floor(t1) + 2, size[k] - 1), 0);
    }
    int tw = (t->width + CU_GL_ONES_TILE - 1) / CU_GL_ONES_TILE;
    for (int ty = a[1] / CU_GL_ONES_TILE; ty <= z[1] / CU_GL_ONES_TILE; ty++)
        for (int tx = a[0] / CU_GL_ONES_TILE; tx <= z[0] / CU_GL_ONES_TILE; tx++)
            if (!t->ones[(size_t)ty * (size_t)tw + (size_t)tx]) return false;
    return true;
}

/* Visible chunks near to far, in two multi-draws: those the shadow may darken (progs[0], with
 * the far skirt), then the wholly lit ones (progs[1], no shadow fetch). */
static void draw_chunks(const cu_gl_mesh_info *m, const view_basis *b, const float *vp, const GLuint progs[2],
                        const shadow_lookup *sl) {
    int nc = m->chunk_n, nch = nc * nc;
    size_t most = (size_t)nch * 5 + 1;
    if (!cu_grow((void **)&r.md_count, &r.md_cap, most, sizeof *r.md_count, 64, 0) ||
        !cu_grow((void **)&r.md_first, &r.md_cap2, most, sizeof *r.md_first, 64, 0) ||
        !cu_grow((void **)&r.chunk_lod, &r.lod_cap, (size_t)nch, sizeof *r.chunk_lod, 64, 0) ||
        !cu_grow((void **)&r.vis, &r.vis_cap, (size_t)nch, sizeof *r.vis, 64, 0))
        return;
    int nvis = 0;
    for (int i = 0; i < nch; i++) {
        const cu_gl_chunk *c = &m->chunks[i];
        r.chunk_lod[i] = -1;
        int out[5] = {0, 0, 0, 0, 0};
        for (int j = 0; j < 8; j++) {
            float x = (float)((j & 1 ? c->hi[0] : c->lo[0]) - b->eye.x);
            float y = (float)((j & 2 ? c->hi[1] : c->lo[1]) - b->eye.y);
            float z = (float)((j & 4 ? c->hi[2] : c->lo[2]) - b->eye.z);
            float cx = vp[0] * x + vp[4] * y + vp[8] * z + vp[12];
            float cy = vp[1] * x + vp[5] * y + vp[9] * z + vp[13];
            float cw = vp[3] * x + vp[7] * y + vp[11] * z + vp[15];
            out[0] += cx < -cw;
            out[1] += cx > cw;
            out[2] += cy < -cw;
            out[3] += cy > cw;
            out[4] += cw <= 0;
        }
        if (out[0] == 8 || out[1] == 8 || out[2] == 8 || out[3] == 8 || out[4] == 8) continue;
        double dx = b->eye.x < c->lo[0] ? c->lo[0] - b->eye.x : (b->eye.x > c->hi[0] ? b->eye.x - c->hi[0] : 0);
        double dy = b->eye.y < c->lo[1] ? c->lo[1] - b->eye.y : (b->eye.y > c->hi[1] ? b->eye.y - c->hi[1] : 0);
        double dz = b->eye.z < c->lo[2] ? c->lo[2] - b->eye.z : (b->eye.z > c->hi[2] ? b->eye.z - c->hi[2] : 0);
        double d = sqrt(dx * dx + dy * dy + dz * dz), size = c->hi[0] - c->lo[0];
        int lod = 0;
        for (double lim = CHUNK_LOD_NEAR * size; d > lim && lod < CHUNK_LOD_MAX; lim *= 2) lod++;
        r.chunk_lod[i] = (signed char)lod;
        r.vis[nvis++] = (struct sort_item){(float)d, i};
    }
    qsort(r.vis, (size_t)nvis, sizeof *r.vis, cmp_near_first);
    int k = 0, split = 0, lit_n = 0;
    for (int pass = 0; pass < 2; pass++) {
        for (int v = 0; v < nvis; v++) {
            int i = r.vis[v].i, cx = i % nc, cz = i / nc, lod = r.chunk_lod[i];
            const cu_gl_chunk *c = &m->chunks[i];
            if (lit_chunk(c, sl) != (pass == 1)) continue;
            lit_n += pass;
            r.md_count[k] = c->count[lod];
            r.md_first[k] = (const void *)((size_t)c->first[lod] * sizeof(uint32_t));
            k++;
            const int nb[4] = {cz > 0 ? i - nc : -1, cz < nc - 1 ? i + nc : -1, cx > 0 ? i - 1 : -1,
                               cx < nc - 1 ? i + 1 : -1};
            for (int e = 0; e < 4; e++) {
                if (nb[e] >= 0 && r.chunk_lod[nb[e]] == lod) continue;
                r.md_count[k] = c->skirt_count[lod][e];
                r.md_first[k] = (const void *)((size_t)c->skirt_first[lod][e] * sizeof(uint32_t));
                k++;
            }
        }
        if (pass == 0) {
            if (m->extra_count > 0) {
                r.md_count[k] = m->extra_count;
                r.md_first[k] = (const void *)((size_t)m->extra_first * sizeof(uint32_t));
                k++;
            }
            split = k;
        }
    }
    r.chunks_drawn = nvis + (m->extra_count > 0);
    r.lit_chunks = lit_n;
    r.tris_drawn = 0;
    for (int q = 0; q < k; q++) r.tris_drawn += r.md_count[q] / 3;
    if (split) {
        glUseProgram(progs[0]);
        glMultiDrawElements(GL_TRIANGLES, r.md_count, GL_UNSIGNED_INT, r.md_first, split);
    }
    if (k > split) {
        glUseProgram(progs[1]);
        glMultiDrawElements(GL_TRIANGLES, r.md_count + split, GL_UNSIGNED_INT, r.md_first + split, k - split);
    }
}

static int cmp_far_first(const void *a, const void *b) {
    float da = ((const struct sort_item *)a)->d2, db = ((const struct sort_item *)b)->d2;
    if (da != db) return da > db ? -1 : 1;
    int ia = ((const struct sort_item *)a)->i, ib = ((const struct sort_item *)b)->i;
    return (ia > ib) - (ia < ib); /* stable: declaration order among equal distances */
}

/* QUAD_SPLIT: a scissored quad drawn on its own with a scissor rectangle (draw_quads): one whose
 * scissor spares more than SPLIT_PX pixels of its box (one 64² bin of llvmpipe's rasteriser); the
 * others batch with their box as a discard rectangle. Measured on the 200-cloud field
 * (docs/sky_scale.md "Layer pools", CPU of all threads per direct frame, two runs each): every
 * scissored quad alone 110 draws, 102.9–103.8 ms; this 26 draws, 104.8–105.7 ms; none alone 3
 * draws, 113.8–118.6 ms (discarded pixels are rasterised and their fragments started). */
#define SPLIT_PX 4096.0
enum { QUAD_UNDER = 1, QUAD_MAGNIFIED = 2, QUAD_EMPTY = 4, QUAD_SCISSOR = 8, QUAD_FADE = 16, QUAD_SPLIT = 32 };

/* Shortcuts that leave every pixel as it was (renderer.h, cu_renderer_set_shortcuts):
 * - the under view is fetched only where its weight is non-zero (the 3-fetch program otherwise);
 * - a quad's pixels are shaded only inside the screen box of the part of it where some layer in
 *   use can be non-zero: the union of the layers' content boxes, grown by the filter footprint
 *   of the coarsest mip level that can be sampled there (outside it every fetch returns zero,
 *   and "over" with zero keeps the pixel). The box is a scissor rectangle, so the quad's
 *   geometry and interpolation are untouched; an all-zero quad is not drawn;
 * - a quad that is magnified everywhere (every pixel smaller than 0.7 texels of every layer in
 *   use) samples level 0 bilinearly, which is what the mip-mapped filter does for magnification,
 *   without llvmpipe's per-pixel level selection.
 * The level of detail is bounded from above analytically: a pixel at distance d from the eye
 * seeing the quad's plane (perpendicular distance D) covers at most d²/D · 2 tan(fov/2) / height
 * metres of it (a pixel off the view axis subtends less, not more), and d is largest at a
 * corner. Writes rect (x0, y0, x1, y1 in the quad's ±1 corner coordinates) and returns QUAD_*. */
static int plan_quad(const cu_cloud_quad *q, const float w[CU_CLOUD_LAYERS], const view_basis *b, int vp_h,
                     float rect[4]) {
    rect[0] = -1; rect[1] = -1; rect[2] = 1; rect[3] = 1;
    bool under = w[3] != 0.0f;
    if (r.exact_only) return QUAD_UNDER;
    int flags = under ? QUAD_UNDER : 0;
    double cy = cos(q->yaw), sy = sin(q->yaw), ct = cos(q->tilt), st = sin(q->tilt);
    cu_v3 n = cu_v3_make(ct * cy, -st, ct * sy), up = cu_v3_make(st * cy, ct, st * sy);
    cu_v3 right = cu_v3_cross(up, n);
    cu_v3 c = cu_v3_make(q->center[0], q->center[1], q->center[2]);
    cu_v3 rel = cu_v3_sub(c, b->eye);
    double D = fabs(cu_v3_dot(n, rel)), d2max = 0;
    for (int k = 0; k < 4; k++) {
        cu_v3 p = cu_v3_add(rel, cu_v3_add(cu_v3_scale(right, (k & 1 ? 1 : -1) * q->half_size[0]),
                                           cu_v3_scale(up, (k & 2 ? 1 : -1) * q->half_size[1])));
        double d2 = cu_v3_dot(p, p);
        if (d2 > d2max) d2max = d2;
    }
    /* metres of the quad under one pixel, at most; infinite when the eye is (nearly) in its plane */
    double rho = D > 1e-6 * sqrt(d2max) ? d2max / D * 2.0 * b->tan_half / (vp_h > 0 ? vp_h : 1) : INFINITY;
    double lod_max = -INFINITY;
    bool any = false, magnified = true;
    double u0 = 1, v0 = 1, u1 = 0, v1 = 0; /* union of the ring layers' boxes, uv */
    for (int k = 0; k < 3; k++) {
        cu_gl_texture_info_t ti;
        if (w[k] == 0.0f || !cu_gl_texture_info(q->layers[k], &ti)) continue;
        double tex_m = fmin(2.0 * q->half_size[0] / ti.width, 2.0 * q->half_size[1] / ti.height);
        double lod = tex_m > 0 ? log2(rho / tex_m) : INFINITY;
        if (!(lod <= -0.5) && ti.mipmaps) magnified = false;
        if (!ti.mipmaps) lod = fmin(lod, 0.0);
        if (lod > lod_max) lod_max = lod;
        if (ti.box[0] > ti.box[2]) continue; /* all zero */
        /* coarsest level sampled: floor(lod) + 1 for trilinear (lod is an upper bound); the box
         * filters of the chain and its bilinear footprint reach less than 2^(L+2) level-0 texels */
        int levels = 1;
        while ((ti.width >> levels) > 0 || (ti.height >> levels) > 0) levels++;
        double L = lod <= 0 ? 0 : fmin(floor(lod) + 1, levels);
        double m = ldexp(1.0, (int)L + 2);
        if (!isfinite(lod)) m = 1e9;
        u0 = fmin(u0, (ti.box[0] - m) / ti.width);
        u1 = fmax(u1, (ti.box[2] + 1 + m) / ti.width);
        v0 = fmin(v0, (ti.box[1] - m) / ti.height);
        v1 = fmax(v1, (ti.box[3] + 1 + m) / ti.height);
        any = true;
    }
    if (magnified) flags |= QUAD_MAGNIFIED;
    if (under) {
        /* the under view's uv is rotated on the quad: draw all of it */
        cu_gl_texture_info_t ti;
        if (cu_gl_texture_info(q->layers[3], &ti) && ti.mipmaps) {
            double tex_m = fmin(2.0 * q->half_size[0] / ti.width, 2.0 * q->half_size[1] / ti.height);
            if (!(tex_m > 0 && log2(rho / tex_m) <= -0.5)) flags &= ~QUAD_MAGNIFIED;
        }
        return flags;
    }
    if (!any) return flags | QUAD_EMPTY;
    u0 = fmax(u0, 0.0); v0 = fmax(v0, 0.0); u1 = fmin(u1, 1.0); v1 = fmin(v1, 1.0);
    if (u0 >= u1 || v0 >= v1) return flags | QUAD_EMPTY;
    rect[0] = (float)(2 * u0 - 1); /* corner x = 2u − 1, corner y = 1 − 2v (t = 0 is the top row) */
    rect[2] = (float)(2 * u1 - 1);
    rect[1] = (float)(1 - 2 * v1);
    rect[3] = (float)(1 - 2 * v0);
    return flags;
}

/* The pixel box of eye-relative points pts[0..n) under vp (column-major), one pixel wider on every
 * side and clipped to the w×h target: false when a point's clip w is not above wmin (behind the
 * eye); an empty box {0, 0, 0, 0} when nothing of it is on the target. */
static bool pixel_box(const cu_v3 *pts, int n, const float *vp, int w, int h, double wmin, int box[4]) {
    double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
    for (int k = 0; k < n; k++) {
        cu_v3 p = pts[k];
        double c[4];
        for (int i = 0; i < 4; i++) c[i] = vp[i] * p.x + vp[4 + i] * p.y + vp[8 + i] * p.z + vp[12 + i];
        if (!(c[3] > wmin)) return false;
        double sx = (c[0] / c[3] * 0.5 + 0.5) * w, syy = (c[1] / c[3] * 0.5 + 0.5) * h;
        x0 = fmin(x0, sx); x1 = fmax(x1, sx); y0 = fmin(y0, syy); y1 = fmax(y1, syy);
    }
    double bx0 = fmax(floor(x0) - 1, 0), by0 = fmax(floor(y0) - 1, 0);
    double bx1 = fmin(ceil(x1) + 1, w), by1 = fmin(ceil(y1) + 1, h);
    if (bx1 <= bx0 || by1 <= by0) { box[0] = box[1] = box[2] = box[3] = 0; return true; }
    box[0] = (int)bx0; box[1] = (int)by0; box[2] = (int)(bx1 - bx0); box[3] = (int)(by1 - by0);
    return true;
}

/* The pixel box (x, y, w, h; GL's lower-left origin) that holds the projection of the quad's
 * corner-coordinate rectangle, one pixel wider on every side; false when a corner is behind the
 * eye (then no box). vp maps eye-relative positions to clip space (column-major). */
static bool screen_box(const cu_cloud_quad *q, const float rect[4], const view_basis *b, const float *vp, int w, int h,
                       int box[4]) {
    double cy = cos(q->yaw), sy = sin(q->yaw), ct = cos(q->tilt), st = sin(q->tilt);
    cu_v3 n = cu_v3_make(ct * cy, -st, ct * sy), up = cu_v3_make(st * cy, ct, st * sy);
    cu_v3 right = cu_v3_cross(up, n);
    cu_v3 rel = cu_v3_sub(cu_v3_make(q->center[0], q->center[1], q->center[2]), b->eye);
    cu_v3 pts[4];
    for (int k = 0; k < 4; k++)
        pts[k] = cu_v3_add(rel, cu_v3_add(cu_v3_scale(right, rect[k & 1 ? 2 : 0] * q->half_size[0]),
                                          cu_v3_scale(up, rect[k & 2 ? 3 : 1] * q->half_size[1])));
    return pixel_box(pts, 4, vp, w, h, 1e-6, box);
}

/* The programs and uniforms of the cloud quads for this frame (they persist in the programs, so
 * draw_quads may be called for several ranges and framebuffers). */
typedef struct cloud_progs { GLuint prog[3]; } cloud_progs;

static cloud_progs setup_cloud_programs(const cu_frame_desc *f, const view_basis *b, const float *vp, cu_v3 irr,
                                        float exposure) {
    cloud_progs cp;
    static const char *samplers[CU_CLOUD_LAYERS] = {"u_layer0", "u_layer1", "u_layer2", "u_layer3"};
    static const char *prev_samplers[CU_CLOUD_LAYERS] = {"u_prev0", "u_prev1", "u_prev2", "u_prev3"};
    cp.prog[0] = cu_gl_program(r.cloud);
    cp.prog[1] = cu_gl_program(r.cloud_under);
    cp.prog[2] = cu_gl_program(r.cloud_fade);
    for (int k = 0; k < CU_CLOUD_LAYERS; k++) {
        glUseProgram(cp.prog[2]);
        glUniform1i(glGetUniformLocation(cp.prog[2], prev_samplers[k]), CU_CLOUD_LAYERS + k);
    }
    for (int v = 0; v < 3; v++) {
        glUseProgram(cp.prog[v]);
        glUniformMatrix4fv(glGetUniformLocation(cp.prog[v], "u_view_proj"), 1, GL_FALSE, vp);
        set3(cp.prog[v], "u_eye", b->eye.x, b->eye.y, b->eye.z);
        set3(cp.prog[v], "u_irradiance", irr.x, irr.y, irr.z);
        set3(cp.prog[v], "u_sky", f->cloud_sky[0], f->cloud_sky[1], f->cloud_sky[2]);
        set3(cp.prog[v], "u_ground", f->cloud_ground[0], f->cloud_ground[1], f->cloud_ground[2]);
        glUniform1i(glGetUniformLocation(cp.prog[v], "u_split"), f->cloud_split ? 1 : 0);
        glUniform1f(glGetUniformLocation(cp.prog[v], "u_exposure"), exposure);
        for (int k = 0; k < CU_CLOUD_LAYERS; k++) glUniform1i(glGetUniformLocation(cp.prog[v], samplers[k]), k);
    }
    return cp;
}

/* The slot of a quad's layers that program variant v samples, and whether its texture matters
 * there: a layer whose weight (or fade) is 0 adds 0 × a finite fetch, so any array may stand in. */
static bool slot_sampled(int v, int unit) { return unit < 3 || (unit == 3 && v > 0) || v == 2; }

/* Draw the sorted quads [from, to) (their instance data in r.inst) into the bound framebuffer.
 * Every layer is a slice of a 2D array (a layer pool, docs/sky_scale.md "Layer pools"), its slice
 * and decode instance attributes; the quads drawn (empty ones left out) are copied into one
 * stream in the same back-to-front order, and consecutive ones that use the same program and
 * sampling and whose layers in use lie in the same arrays go into one instanced draw. A scissored
 * quad's box (its content on screen) is its instance's box, outside which the fragment shader
 * discards: the same pixels as the scissor rectangle, so scissored quads batch too, except those
 * with QUAD_SPLIT, drawn alone with the scissor. So draws <= 1 + the changes of (program,
 * sampling, arrays) along the order + 2 x the QUAD_SPLIT quads. */
static void draw_quads(const cu_frame_desc *f, const cloud_progs *cp, int from, int to) {
    if (to <= from) return;
    if (!cu_grow((void **)&r.stream, &r.stream_cap, (size_t)(to - from) * STREAM_FLOATS, sizeof(float), 64, 0) ||
        !cu_grow((void **)&r.order_drawn, &r.drawn_cap, (size_t)(to - from), sizeof(int), 64, 0))
        return;
    static const float plain[4] = {1, 1, 1, 0};
    int m = 0;
    for (int j = from; j < to; j++) {
        if (r.quad_flags[j] & QUAD_EMPTY) continue;
        const cu_cloud_quad *q = &f->clouds[r.order[j].i];
        const float *o = r.inst + (size_t)j * INST_FLOATS;
        float *d = r.stream + (size_t)m * STREAM_FLOATS;
        memcpy(d, o, 3 * sizeof(float));
        d[3] = o[11];
        memcpy(d + 4, o + 3, 8 * sizeof(float)); /* half size, yaw, tilt, weights */
        if ((r.quad_flags[j] & (QUAD_SCISSOR | QUAD_SPLIT)) == QUAD_SCISSOR) { /* the scissor rectangle's pixel centres */
            const int *bx = r.quad_box[j];
            d[12] = (float)bx[0]; d[13] = (float)bx[1];
            d[14] = (float)(bx[0] + bx[2]); d[15] = (float)(bx[1] + bx[3]);
        } else {
            d[12] = d[13] = -1e30f;
            d[14] = d[15] = 1e30f;
        }
        memcpy(d + 16, o + 12, 4 * sizeof(float));
        for (int k = 0; k < CU_CLOUD_LAYERS; k++) {
            cu_gl_texture_info_t ti, tp;
            bool a = cu_gl_texture_info(q->layers[k], &ti) != 0, b = cu_gl_texture_info(q->prev[k], &tp) != 0;
            d[20 + k] = a ? (float)ti.slice : 0.0f;
            d[24 + k] = b ? (float)tp.slice : 0.0f;
            memcpy(d + 28 + 4 * k, a ? ti.decode : plain, sizeof plain);
            memcpy(d + 44 + 4 * k, b ? tp.decode : plain, sizeof plain);
        }
        r.order_drawn[m] = j;
        m++;
    }
    if (m == 0) return;
    glBindBuffer(GL_ARRAY_BUFFER, r.stream_vbo);
    if ((size_t)m > r.stream_vbo_cap) {
        r.stream_vbo_cap = (size_t)m;
        glBufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(r.stream_vbo_cap * STREAM_FLOATS * sizeof(float)), NULL, GL_STREAM_DRAW);
    }
    glBufferSubData(GL_ARRAY_BUFFER, 0, (GLsizeiptr)((size_t)m * STREAM_FLOATS * sizeof(float)), r.stream);
    GLuint bound_prog = 0, bound_sampler = 0, bound_tex[2 * CU_CLOUD_LAYERS] = {0};
    int start = 0;
    while (start < m) {
        int j0 = r.order_drawn[start];
        int fl = r.quad_flags[j0] & (QUAD_UNDER | QUAD_MAGNIFIED | QUAD_FADE);
        int v = (fl & QUAD_FADE) ? 2 : (fl & QUAD_UNDER) ? 1 : 0;
        int units = v == 2 ? 2 * CU_CLOUD_LAYERS : CU_CLOUD_LAYERS;
        GLuint want[2 * CU_CLOUD_LAYERS] = {0}; /* 0: not decided by a quad of the run yet */
        int end = start;
        bool sc = (r.quad_flags[j0] & QUAD_SPLIT) != 0;
        if (sc) {
            glEnable(GL_SCISSOR_TEST);
            glScissor(r.quad_box[j0][0], r.quad_box[j0][1], r.quad_box[j0][2], r.quad_box[j0][3]);
        }
        while (end < m && (!sc || end == start)) {
            int j = r.order_drawn[end];
            if (end > start && (r.quad_flags[j] & QUAD_SPLIT)) break;
            if ((r.quad_flags[j] & (QUAD_UNDER | QUAD_MAGNIFIED | QUAD_FADE)) != fl) break;
            const cu_cloud_quad *q = &f->clouds[r.order[j].i];
            const float *o = r.inst + (size_t)j * INST_FLOATS;
            GLuint got[2 * CU_CLOUD_LAYERS];
            memcpy(got, want, sizeof got);
            bool fits = true;
            for (int u = 0; u < units && fits; u++) {
                int k = u % CU_CLOUD_LAYERS;
                if (!slot_sampled(v, u) || (u < CU_CLOUD_LAYERS ? o[7 + k] : o[12 + k]) == 0.0f) continue;
                GLuint t = cu_gl_texture(u < CU_CLOUD_LAYERS ? q->layers[k] : q->prev[k]);
                if (!t) continue; /* its weight is 0 (draw_clouds) */
                if (!got[u]) got[u] = t;
                else fits = got[u] == t;
            }
            if (!fits) break;
            memcpy(want, got, sizeof want);
            end++;
        }
        GLuint prog = cp->prog[v];
        if (prog != bound_prog) { glUseProgram(prog); bound_prog = prog; }
        GLuint smp = (fl & QUAD_MAGNIFIED) ? r.bilinear : 0;
        for (int u = 0; u < units; u++) {
            if (!slot_sampled(v, u)) continue;
            GLuint t = want[u] ? want[u] : (bound_tex[u] ? bound_tex[u] : r.clear);
            if (t != bound_tex[u]) {
                glActiveTexture(GL_TEXTURE0 + (GLenum)u);
                glBindTexture(GL_TEXTURE_2D_ARRAY, t);
                bound_tex[u] = t;
                r.cstats.binds++;
            }
        }
        if (smp != bound_sampler)
            for (int u = 0; u < CU_CLOUD_LAYERS; u++) glBindSampler((GLuint)u, smp);
        bound_sampler = smp;
        /* baseInstance needs GL 4.2, so offset the instance attributes instead */
        GLsizei stride = STREAM_FLOATS * sizeof(float);
        size_t off = (size_t)start * (size_t)stride;
        for (GLuint a = 1; a < 16; a++)
            glVertexAttribPointer(a, 4, GL_FLOAT, GL_FALSE, stride, (void *)(off + (a - 1) * 4 * sizeof(float)));
        glDrawArraysInstanced(GL_TRIANGLE_STRIP, 0, 4, end - start);
        cu_gl_count_draw(1);
        r.cstats.draws++;
        r.cstats.split += sc;
        if (sc) glDisable(GL_SCISSOR_TEST);
        start = end;
    }
    for (int k = 0; k < CU_CLOUD_LAYERS && bound_sampler; k++) glBindSampler((GLuint)k, 0);
    glBindBuffer(GL_ARRAY_BUFFER, r.inst_vbo);
}

/* ---------------------------------------------------------------- the far-cloud cache
 *
 * docs/sky_scale.md §5. The farthest quads of the back-to-front order (a prefix of it, so the
 * blending order is the direct path's) are drawn once into premultiplied RGBA16F textures seen
 * from the frame's eye with a field CACHE_MARGIN wider on each side at the frame's pixel size,
 * and composited by passes that look each pixel's ray up in them (the nearest texel: bilinear
 * filtering measured worse, blurring the terrain's silhouettes across the cached quads; exactly
 * the texel centres while the orientation and eye are the cache's). The prefix is cut into up to
 * CACHE_SLICES depth slices, each a contiguous range of the order (farthest first, so compositing
 * them back to front keeps the blending order), each drawn from the eye of the frame that made it
 * and reprojected for the eye's translation since as the plane at its depth d (a homography;
 * a point at view depth z then lands off by |t|·|1/z − 1/d| radians, about), so a far slice
 * outlives a near one and each is made again on its own. A slice is reused while
 * - the frame's field still lies inside its own (a turning camera reuses it until it turns past
 *   the margin), with the same projection, target, exposure and irradiance;
 * - every quad of it moved on screen by at most parallax_px: the eye's translation against the
 *   plane (at the quad's nearest and farthest view depth), the quad's own move, size change,
 *   yaw, tilt and under-view turn, in metres at its nearest view depth, times the most pixels a
 *   metre at unit depth spans anywhere on screen; and the terrain kept in it (beyond its near
 *   plane) by at most parallax_px too;
 * - every quad of it keeps its layer weights and fades within weight_tol, its textures and flags;
 * - and every slice farther than it is reused (the ranges follow each other in the order).
 * Terrain: a slice's camera has its near plane at `near`, 0.8 of its nearest quad's view depth
 * (the frame's near plane when a quad reaches about the eye: a cloud overhead; such a slice is
 * reused only for the very same view); the terrain's depth is drawn into the slice with it, so the
 * terrain beyond the plane hides its quads as in the direct frame and the nearer terrain is
 * clipped away. Its composite lies at the view depth (near − t·fwd) / g, t the eye's translation
 * since and g the least cosine-like factor between the frame's field and the slice's axis (1 when
 * the orientation is the slice's), so every terrain point the slice left out lies in front of it
 * and hides it, and it must lie in front of every quad of the slice (else the slice is made
 * again). Slices are made only when the camera's speed and turn of the last frame let them last
 * reuse_frames frames (so every first frame of a view, and every frame of a camera that jumps or
 * turns fast, is drawn directly, with no cost added), and only for the prefix and cuts that save
 * pixels by the cost model of cache_plan; a still camera makes one slice; a slice that was not
 * reused once delays the next by 2, 4, 8, 16 frames (a camera that has just stopped may make one
 * at once). */

#define CACHE_IDS (2 * CU_CLOUD_LAYERS)
#define CACHE_TILE 64 /* pixels: the composite covers only the tiles the cached quads' boxes touch (aligned) */
#define CACHE_MARGIN 0.125 /* the cache's field beyond the frame's on each side, a fraction of its size */

typedef struct cache_quad {
    float inst[INST_FLOATS];
    uint32_t ids[CACHE_IDS];
    unsigned char flags;
    double zmin, zmax; /* nearest and farthest view depth of the quad's corners when cached */
} cache_quad;

static void quad_ids(const cu_cloud_quad *q, uint32_t ids[CACHE_IDS]) {
    for (int k = 0; k < CU_CLOUD_LAYERS; k++) {
        ids[k] = q->layers[k].id;
        ids[CU_CLOUD_LAYERS + k] = q->prev[k].id;
    }
}

/* Nearest and farthest view depth (along fwd, from eye) of the corners of the quad of instance
 * data o (every point of the quad lies between them). */
static void quad_zrange(const float *o, cu_v3 eye, cu_v3 fwd, double *zlo, double *zhi) {
    double cy = cos(o[5]), sy = sin(o[5]), ct = cos(o[6]), st = sin(o[6]);
    cu_v3 n = cu_v3_make(ct * cy, -st, ct * sy), up = cu_v3_make(st * cy, ct, st * sy);
    cu_v3 right = cu_v3_cross(up, n);
    cu_v3 rel = cu_v3_sub(cu_v3_make(o[0], o[1], o[2]), eye);
    double lo = INFINITY, hi = -INFINITY;
    for (int k = 0; k < 4; k++) {
        cu_v3 p = cu_v3_add(rel, cu_v3_add(cu_v3_scale(right, (k & 1 ? 1 : -1) * (double)o[3]),
                                           cu_v3_scale(up, (k & 2 ? 1 : -1) * (double)o[4])));
        double z = cu_v3_dot(p, fwd);
        lo = fmin(lo, z);
        hi = fmax(hi, z);
    }
    *zlo = lo;
    if (zhi) *zhi = hi;
}

static double quad_zmin(const float *o, cu_v3 eye, cu_v3 fwd) {
    double z;
    quad_zrange(o, eye, fwd, &z, NULL);
    return z;
}

/* The most pixels one metre at view depth 1 m spans anywhere on the screen (the corners of the
 * image plane magnify by 1 + tan², the worst case over directions). */
static double pixels_per_radian(const view_basis *b, int h) {
    double t2 = b->tan_half * b->tan_half * (1 + b->aspect * b->aspect);
    return (h > 0 ? h : 1) / (2.0 * b->tan_half) * (1 + t2);
}

/* How far (metres) the quad's content may have moved since it was cached: the eye's and the
 * centre's displacement, the change of its size, and its turn (yaw, tilt, under view) times its
 * half diagonal. */
static double quad_move(const float *a, const float *c, double eye_move) {
    double dc = sqrt((double)(a[0] - c[0]) * (a[0] - c[0]) + (double)(a[1] - c[1]) * (a[1] - c[1]) +
                     (double)(a[2] - c[2]) * (a[2] - c[2]));
    double rad = sqrt((double)a[3] * a[3] + (double)a[4] * a[4]);
    double turn = fabs((double)a[5] - c[5]) + fabs((double)a[6] - c[6]) + fabs((double)a[11] - c[11]);
    return eye_move + dc + fabs((double)a[3] - c[3]) + fabs((double)a[4] - c[4]) + rad * turn;
}

static double cache_px(void) { return r.cache_desc.parallax_px > 0 ? r.cache_desc.parallax_px : 0.5; }

/* The screen error (radians, times the pixels per radian gives pixels) of a point at view depth z
 * of a slice reprojected as the plane 1/inv_d after the eye moved by em metres: the point is drawn
 * where the plane's point on its ray from the slice's eye is, off by em·|1 − z·inv_d| metres at a
 * view depth of at least z − em. inv_d = 0: rotation only, em / (z − em). */
static double plane_err(double z, double inv_d, double em) {
    if (em == 0) return 0;
    return z > em ? em * fabs(1 - z * inv_d) / (z - em) : INFINITY;
}

/* Corner k (0…3) of the quad of instance data o, in world coordinates. */
static cu_v3 quad_corner(const float *o, int k) {
    double cy = cos(o[5]), sy = sin(o[5]), ct = cos(o[6]), st = sin(o[6]);
    cu_v3 n = cu_v3_make(ct * cy, -st, ct * sy), up = cu_v3_make(st * cy, ct, st * sy);
    cu_v3 right = cu_v3_cross(up, n);
    return cu_v3_add(cu_v3_make(o[0], o[1], o[2]), cu_v3_add(cu_v3_scale(right, (k & 1 ? 1 : -1) * (double)o[3]),
                                                             cu_v3_scale(up, (k & 2 ? 1 : -1) * (double)o[4])));
}

/* The largest angle (radians), seen from the eye now, between a corner of the quad as the slice
 * shows it (the cached corner moved along its ray from the slice's eye onto the slice's plane;
 * with inv_d 0 the ray's direction) and the same corner of the quad now (o): the eye's
 * translation against the plane and the quad's own move, size change, yaw and tilt together. */
static double corner_err(const cache_quad *cq, const float *o, const cache_slice *sl, cu_v3 eye) {
    double worst = 0;
    for (int k = 0; k < 4; k++) {
        cu_v3 pc = cu_v3_sub(quad_corner(cq->inst, k), sl->b.eye), pn = cu_v3_sub(quad_corner(o, k), eye);
        cu_v3 shown;
        if (sl->inv_d > 0) {
            double z = cu_v3_dot(pc, sl->b.fwd);
            if (!(z > 0)) return INFINITY;
            shown = cu_v3_sub(cu_v3_add(sl->b.eye, cu_v3_scale(pc, 1 / (z * sl->inv_d))), eye);
        } else {
            shown = pc;
        }
        worst = fmax(worst, atan2(cu_v3_len(cu_v3_cross(shown, pn)), cu_v3_dot(shown, pn)));
    }
    return worst;
}

static bool cache_quad_matches(const cache_quad *cq, const float *o, const uint32_t ids[CACHE_IDS], int flags,
                               const cache_slice *sl, cu_v3 eye, double eye_move, double px_per_rad) {
    const double wt = r.cache_desc.weight_tol > 0 ? r.cache_desc.weight_tol : 1.0 / 128;
    if (memcmp(cq->ids, ids, sizeof cq->ids) != 0) return false;
    /* the programs and sampling (emptiness follows from the textures and weights, or is the
     * frame's screen box, which the cache's field exceeds) */
    if ((cq->flags & (QUAD_UNDER | QUAD_MAGNIFIED | QUAD_FADE)) != (flags & (QUAD_UNDER | QUAD_MAGNIFIED | QUAD_FADE)))
        return false;
    for (int k = 0; k < CU_CLOUD_LAYERS; k++)
        if (fabs((double)cq->inst[7 + k] - o[7 + k]) > wt || fabs((double)cq->inst[12 + k] - o[12 + k]) > wt) return false;
    if (!(cq->zmin - eye_move > 0)) return quad_move(cq->inst, o, eye_move) == 0; /* reaching the eye's plane: only while nothing moved */
    if (!memcmp(cq->inst, o, sizeof cq->inst) && eye_move == 0) return true;
    return corner_err(cq, o, sl, eye) * px_per_rad <= cache_px();
}

/* Drop every slice's textures and the framebuffer. */
static void cache_release(void) {
    for (int k = 0; k < CACHE_SLICES; k++)
        if (r.cache_s[k].color) {
            glDeleteTextures(1, &r.cache_s[k].color);
            r.cache_s[k].color = 0;
        }
    if (r.cache_depth) glDeleteTextures(1, &r.cache_depth);
    if (r.cache_fbo) glDeleteFramebuffers(1, &r.cache_fbo);
    r.cache_fbo = r.cache_depth = 0;
    r.cache_ns = 0;
}

static GLuint cache_texture(int w, int h, bool depth) {
    GLuint t;
    glGenTextures(1, &t);
    glBindTexture(GL_TEXTURE_2D, t);
    if (!depth) glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA16F, w, h, 0, GL_RGBA, GL_FLOAT, NULL);
    else glTexImage2D(GL_TEXTURE_2D, 0, GL_DEPTH_COMPONENT32F, w, h, 0, GL_DEPTH_COMPONENT, GL_FLOAT, NULL);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glBindTexture(GL_TEXTURE_2D, 0);
    return t;
}

/* The framebuffer with slice k's colour and the shared depth, w×h, bound; false (and nothing
 * held) when it cannot be made. Other slices of another size are dropped. */
static bool cache_targets(int w, int h, int k) {
    if (r.cache_fbo && (r.cache_tw != w || r.cache_th != h)) cache_release();
    if (!r.cache_fbo) {
        r.cache_depth = cache_texture(w, h, true);
        glGenFramebuffers(1, &r.cache_fbo);
        r.cache_tw = w;
        r.cache_th = h;
    }
    if (!r.cache_s[k].color) r.cache_s[k].color = cache_texture(w, h, false);
    glBindFramebuffer(GL_FRAMEBUFFER, r.cache_fbo);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, r.cache_s[k].color, 0);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_TEXTURE_2D, r.cache_depth, 0);
    bool ok = glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
    if (!ok) {
        CU_WARN(TAG, "far-cloud cache framebuffer %dx%d incomplete: clouds drawn directly", w, h);
        cache_release();
    }
    return ok;
}

/* NDC z of view depth z (the projection of basis_view_proj; with glClipControl's 0..1 range it is
 * also the window depth). */
static double ndc_of_depth(const view_basis *b, bool rz, double z) {
    double n = b->near_p, F = b->far_p;
    double p10 = rz ? n / (F - n) : -(F + n) / (F - n), p14 = rz ? F * n / (F - n) : -2.0 * F * n / (F - n);
    return (-p10 * z + p14) / z;
}

/* The homogeneous map (row-major 3×3) from a window position (x, y, 1) of the frame of basis b,
 * w×h pixels, to (u·s, v·s, s), u, v the slice's texture coordinates: the pixel's ray
 * D = fwd + x'·tx·right + y'·ty·up (x', y' in −1…1) from the frame's eye meets the slice's plane
 * (view depth d = 1/inv_d of the slice's camera) at t + D·(d − t·f)/(D·f) from the slice's eye,
 * t the eye's translation since and f the slice's axis, which the slice's camera projects; times
 * (D·f)/d that is H·D, H = (1 − (t·f)·inv_d)·I + inv_d·t fᵀ (the identity while the eye stays). */
static void cache_reproj(const cache_slice *sl, const view_basis *b, int w, int h, double M[9]) {
    double tx = b->tan_half * b->aspect, ty = b->tan_half;
    cu_v3 a[3] = {cu_v3_scale(b->right, 2 * tx / w), cu_v3_scale(b->up, 2 * ty / h),
                  cu_v3_sub(cu_v3_sub(b->fwd, cu_v3_scale(b->right, tx)), cu_v3_scale(b->up, ty))};
    cu_v3 t = cu_v3_sub(b->eye, sl->b.eye);
    if ((t.x != 0 || t.y != 0 || t.z != 0) && sl->inv_d > 0) {
        double c = 1 - cu_v3_dot(t, sl->b.fwd) * sl->inv_d;
        for (int j = 0; j < 3; j++)
            a[j] = cu_v3_add(cu_v3_scale(a[j], c), cu_v3_scale(t, sl->inv_d * cu_v3_dot(sl->b.fwd, a[j])));
    }
    cu_v3 rows[3] = {cu_v3_add(cu_v3_scale(sl->b.right, 0.5 / r.cache_tx), cu_v3_scale(sl->b.fwd, 0.5)),
                     cu_v3_add(cu_v3_scale(sl->b.up, 0.5 / r.cache_ty), cu_v3_scale(sl->b.fwd, 0.5)),
                     sl->b.fwd};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) M[3 * i + j] = cu_v3_dot(rows[i], a[j]);
}

/* Whether the frame's field lies inside the slice's (a texel and a half from its border), and the
 * least dot product g of the frame's corner rays (fwd + x·tx·right + y·ty·up, |x|, |y| = 1)
 * with the slice's axis. */
static bool cache_covers(const cache_slice *sl, const view_basis *b, int w, int h, const double M[9], double *g) {
    double tx = b->tan_half * b->aspect, ty = b->tan_half;
    double eu = 1.5 / r.cache_tw, ev = 1.5 / r.cache_th;
    *g = INFINITY;
    for (int k = 0; k < 4; k++) {
        double X = (k & 1) ? w : 0, Y = (k & 2) ? h : 0;
        double s = M[6] * X + M[7] * Y + M[8];
        if (!(s > 0)) return false;
        double u = (M[0] * X + M[1] * Y + M[2]) / s, v = (M[3] * X + M[4] * Y + M[5]) / s;
        if (!(u >= eu && u <= 1 - eu && v >= ev && v <= 1 - ev)) return false;
        cu_v3 d = cu_v3_add(b->fwd, cu_v3_add(cu_v3_scale(b->right, (k & 1 ? 1 : -1) * tx),
                                              cu_v3_scale(b->up, (k & 2 ? 1 : -1) * ty)));
        *g = fmin(*g, cu_v3_dot(d, sl->b.fwd));
    }
    return *g > 0;
}

/* Composite slice sl at view depth `plane` of the frame, depth-tested against it, scissored to
 * where its content box lands in the frame. */
static void cache_composite(const cache_slice *sl, const view_basis *b, int w, int h, bool rz, double plane,
                            const double M[9], const float scale[3]) {
    /* the content box's corners mapped back into the frame (the inverse of M) */
    double inv[9], det = M[0] * (M[4] * M[8] - M[5] * M[7]) - M[1] * (M[3] * M[8] - M[5] * M[6]) +
                         M[2] * (M[3] * M[7] - M[4] * M[6]);
    int box[4] = {0, 0, w, h};
    if (fabs(det) > 0) {
        inv[0] = (M[4] * M[8] - M[5] * M[7]) / det; inv[1] = (M[2] * M[7] - M[1] * M[8]) / det;
        inv[2] = (M[1] * M[5] - M[2] * M[4]) / det; inv[3] = (M[5] * M[6] - M[3] * M[8]) / det;
        inv[4] = (M[0] * M[8] - M[2] * M[6]) / det; inv[5] = (M[2] * M[3] - M[0] * M[5]) / det;
        inv[6] = (M[3] * M[7] - M[4] * M[6]) / det; inv[7] = (M[1] * M[6] - M[0] * M[7]) / det;
        inv[8] = (M[0] * M[4] - M[1] * M[3]) / det;
        double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
        bool ok = true;
        for (int k = 0; k < 4 && ok; k++) {
            double u = sl->box[k & 1 ? 2 : 0], v = sl->box[k & 2 ? 3 : 1];
            double s = inv[6] * u + inv[7] * v + inv[8];
            ok = s > 0;
            double X = (inv[0] * u + inv[1] * v + inv[2]) / s, Y = (inv[3] * u + inv[4] * v + inv[5]) / s;
            x0 = fmin(x0, X); x1 = fmax(x1, X); y0 = fmin(y0, Y); y1 = fmax(y1, Y);
        }
        if (ok) {
            double bx0 = fmax(floor(x0) - 2, 0), by0 = fmax(floor(y0) - 2, 0);
            double bx1 = fmin(ceil(x1) + 2, w), by1 = fmin(ceil(y1) + 2, h);
            if (bx1 <= bx0 || by1 <= by0) return;
            box[0] = (int)bx0; box[1] = (int)by0; box[2] = (int)(bx1 - bx0); box[3] = (int)(by1 - by0);
        }
    }
    glEnable(GL_SCISSOR_TEST);
    glScissor(box[0], box[1], box[2], box[3]);
    GLuint p = cu_gl_program(r.cache_comp);
    glUseProgram(p);
    glUniform1f(glGetUniformLocation(p, "u_ndc_z"), (float)ndc_of_depth(b, rz, plane));
    float m3[9]; /* column-major */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) m3[3 * j + i] = (float)M[3 * i + j];
    glUniformMatrix3fv(glGetUniformLocation(p, "u_reproj"), 1, GL_FALSE, m3);
    /* the same orientation and eye (M a translation by the margin, to rounding): fetch the texel directly */
    double ox = M[2] * r.cache_tw - 0.0, oy = M[5] * r.cache_th;
    bool aligned = fabs(M[8] - 1) < 1e-9 && fabs(M[6]) < 1e-12 && fabs(M[7]) < 1e-12 && fabs(M[1]) < 1e-12 &&
                   fabs(M[3]) < 1e-12 && fabs(M[0] * r.cache_tw - 1) < 1e-9 && fabs(M[4] * r.cache_th - 1) < 1e-9 &&
                   fabs(ox - round(ox)) < 1e-6 && fabs(oy - round(oy)) < 1e-6;
    glUniform1i(glGetUniformLocation(p, "u_aligned"), aligned ? 1 : 0);
    glUniform3f(glGetUniformLocation(p, "u_scale"), scale[0], scale[1], scale[2]);
    glUniform2i(glGetUniformLocation(p, "u_offset"), (int)round(ox), (int)round(oy));
    glActiveTexture(GL_TEXTURE0);
    glBindTexture(GL_TEXTURE_2D, sl->color);
    glUniform1i(glGetUniformLocation(p, "u_cache"), 0);
    glBindVertexArray(r.empty_vao);
    if (!aligned) {
        glDrawArrays(GL_TRIANGLES, 0, 3);
        cu_gl_count_draw(1);
    } else { /* the runs of touched tiles in each row, in the frame's pixels */
        int dx = (int)round(ox), dy = (int)round(oy);
        for (int ty = 0; ty < r.cache_nty; ty++)
            for (int tx = 0; tx < r.cache_ntx;) {
                if (!sl->tiles[(size_t)ty * r.cache_ntx + (size_t)tx]) { tx++; continue; }
                int t0 = tx;
                while (tx < r.cache_ntx && sl->tiles[(size_t)ty * r.cache_ntx + (size_t)tx]) tx++;
                int x0 = t0 * CACHE_TILE - dx, x1 = tx * CACHE_TILE - dx, y0 = ty * CACHE_TILE - dy, y1 = y0 + CACHE_TILE;
                x0 = x0 < box[0] ? box[0] : x0; y0 = y0 < box[1] ? box[1] : y0;
                x1 = x1 > box[0] + box[2] ? box[0] + box[2] : x1; y1 = y1 > box[1] + box[3] ? box[1] + box[3] : y1;
                if (x1 <= x0 || y1 <= y0) continue;
                glScissor(x0, y0, x1 - x0, y1 - y0);
                glDrawArrays(GL_TRIANGLES, 0, 3);
                cu_gl_count_draw(1);
            }
    }
    glBindVertexArray(r.quad_vao);
    glDisable(GL_SCISSOR_TEST);
}

/* A slice's near plane for quads as near as zmin: nf·zmin (r.cache_nf: 0.8 for an eye that stays,
 * nearer to the quads for one that moves, cache_near_factor), or the frame's own near plane for
 * quads reaching within 5 of it (a cloud about the eye; then the slice holds only while nothing
 * moves or turns). */
static double cache_near(double zmin, const view_basis *b) {
    return zmin > 5 * b->near_p ? r.cache_nf * zmin : b->near_p;
}

/* The near plane's factor for slices made by an eye moving `speed` metres and turning `turn`
 * radians a frame. The gap between the plane and the quads is what lets the composite's plane,
 * (near − t·fwd)/g, stay in front of them while the camera turns (g falls with the turn); the
 * terrain between the plane and the quads is baked into the slice, so the gap also widens the
 * depths whose parallax the slice must bound. An eye that stays keeps 0.8 (today's turning
 * margin); a moving one takes the turn of reuse_frames frames at its rate: 0.99·g, g = cos θ −
 * sin θ·|corner tangent|, at most 0.99 and at least 0.8. */
static double cache_near_factor(const view_basis *b, double speed, double turn, int frames) {
    if (!(speed > 0)) return 0.8;
    double th = turn * frames, tc = b->tan_half * sqrt(1 + b->aspect * b->aspect);
    double g = th < 1 ? cos(th) - sin(th) * tc : 0;
    return fmax(0.8, fmin(0.99, 0.99 * g));
}

/* The plane (1 / its depth) a slice whose content and terrain lie between view depths a and z1 is
 * reprojected as: the one that halves the largest |1/z − 1/d| over them. */
static double slice_inv_d(double a, double z1) { return 0.5 * (1 / a + (z1 > a ? 1 / z1 : 1 / a)); }

/* About how many frames a slice of quads between view depths z0 and z1 stays within parallax_px
 * for an eye moving `speed` metres a frame: its terrain and quads lie in [a, z1], a its near
 * plane, off by em·(1/a − 1/z1)/2 · a/(a − em) radians at most after em metres, and its quads
 * turn to face the eye by `own` radians of screen per metre (their yaw follows the eye: the half
 * diagonal over the distance, at the quad's nearest depth); INFINITY for a still eye, 0 for a
 * slice reaching about the eye that moves or turns. */
static double slice_life(double z0, double z1, double own, const view_basis *b, double speed, double turn, double ppr,
                         double px) {
    if (!(z0 > 5 * b->near_p)) return speed > 0 || turn > 0 ? 0 : INFINITY;
    if (!(speed > 0)) return INFINITY;
    double a = cache_near(z0, b), e = 0.5 * (1 / a - (z1 > a ? 1 / z1 : 1 / a)) + own;
    double em = px * a / (e * ppr * a + px); /* em·e·ppr·a/(a − em) = px */
    return em / speed;
}

/* The quad's own screen motion per metre of the eye's travel (slice_life): a billboard whose yaw
 * (and tilt) follows the eye turns by up to 1/distance radians per metre, which moves its corners
 * by the half diagonal times that along its normal, nearly along the line of sight: on screen
 * that is the half diagonal over the distance again, seen at its nearest view depth. */
static double quad_own_rate(const float *o, cu_v3 eye, double zlo) {
    double dx = o[0] - eye.x, dy = o[1] - eye.y, dz = o[2] - eye.z, dist = sqrt(dx * dx + dy * dy + dz * dz);
    double rad = sqrt((double)o[3] * o[3] + (double)o[4] * o[4]);
    return dist > 0 && zlo > 0 ? rad * rad / (dist * dist) / zlo : INFINITY;
}

/* Which of the sorted quads [from, n) the cache takes next and how they are cut into slices:
 * writes cuts[0] = from < cuts[1] < … < cuts[ns] (slice k: the quads [cuts[k], cuts[k+1])) and
 * returns ns (0: none). A cross-fading quad ends the candidates (its fade changes every frame).
 * Slices are cut far to near, each as deep as lets it last L frames (L = reuse_frames × 1, 2 or
 * 4, the one the cost wants), at most max_s of them; a slice of frames K costs, per frame, its
 * quads' boxes (times the cache's larger field) and a terrain depth pass once per K frames and
 * its composite every frame, against the direct quads' boxes every frame; the prefix and L of
 * least cost are chosen (none when nothing is spared; *spared: what the plan spares a frame);
 * gain[k] is what slice k spares a frame (its quads' boxes less its own cost). A still eye makes one slice. Each slice is reused
 * and made again on its own (draw_clouds), so its life is predicted from its own quads. */
/* The cost model's weights, in pixels of a direct quad's box (three trilinear fetches of compact
 * layers and a blend): a slice's composite per pixel of its quads' boxes (at most the screen), and
 * its terrain depth pass per pixel of the slice. Measured on the 200-cloud bench (docs/sky_scale.md
 * §5, CPU of all threads at 1280×720): the direct quads cost ~38 ns per box pixel (80 ms for 2.1 M),
 * a whole-screen composite ~5.6 ms (0.16 of a box pixel per screen pixel), a terrain depth pass
 * ~4 ms (its vertex stage; 0.1 per cache pixel). */
#define CACHE_COMP_COST 0.16
#define CACHE_TERRAIN_COST 0.1
static int cache_plan(int from, int n, const view_basis *b, int vp_w, int vp_h, double eye_speed, double turn,
                      int max_s, int cuts[CACHE_SLICES + 1], double gain[CACHE_SLICES], double *spared) {
    int frames = r.cache_desc.reuse_frames > 0 ? r.cache_desc.reuse_frames : 8;
    double px = cache_px(), ppr = pixels_per_radian(b, vp_h), screen = (double)vp_w * vp_h, total = 0;
    double grow = (1 + 2 * CACHE_MARGIN) * (1 + 2 * CACHE_MARGIN);
    double k_turn = turn > 0 ? CACHE_MARGIN * 2 * b->tan_half / turn : INFINITY;
    if (k_turn < frames || max_s < 1 || from >= n) return 0;
    if (max_s > CACHE_SLICES) max_s = CACHE_SLICES;
    for (int j = from; j < n; j++) total += r.quad_area[j];
    double best = total;
    int best_ns = 0;
    static const double mult[3] = {1, 2, 4};
    for (int li = 0; li < (eye_speed > 0 ? 3 : 1); li++) {
        double L = frames * mult[li];
        int ns = 0, c[CACHE_SLICES + 1];
        double c_area[CACHE_SLICES], c_k[CACHE_SLICES]; /* each slice's box pixels and life */
        double closed = 0, before = 0, s_area = 0, s_lo = INFINITY, s_hi = -INFINITY, s_own = 0, s_k = 0;
        for (int m = from + 1; m <= n; m++) {
            const float *o = r.inst + (size_t)(m - 1) * INST_FLOATS;
            if (r.quad_flags[m - 1] & QUAD_FADE) break;
            double zlo, zhi;
            quad_zrange(o, b->eye, b->fwd, &zlo, &zhi);
            double own = eye_speed > 0 ? quad_own_rate(o, b->eye, zlo) : 0;
            double k = ns ? fmin(slice_life(fmin(s_lo, zlo), fmax(s_hi, zhi), fmax(s_own, own), b, eye_speed, turn,
                                            ppr, px), k_turn) : 0;
            if (ns && (k >= L || (ns == max_s && k >= frames))) { /* into the open slice */
                s_lo = fmin(s_lo, zlo);
                s_hi = fmax(s_hi, zhi);
                s_own = fmax(s_own, own);
                s_k = k;
            } else { /* a new slice */
                double k1 = fmin(slice_life(zlo, zhi, own, b, eye_speed, turn, ppr, px), k_turn);
                if (ns == max_s || k1 < frames) break;
                if (ns) {
                    closed += (s_area * grow + CACHE_TERRAIN_COST * screen * grow) / s_k + CACHE_COMP_COST * fmin(s_area, screen);
                    c_area[ns - 1] = s_area;
                    c_k[ns - 1] = s_k;
                }
                c[ns++] = m - 1;
                s_area = 0;
                s_lo = zlo;
                s_hi = zhi;
                s_own = own;
                s_k = k1;
            }
            s_area += r.quad_area[m - 1];
            before += r.quad_area[m - 1];
            double cost = (total - before) + closed + (s_area * grow + CACHE_TERRAIN_COST * screen * grow) / s_k +
                          CACHE_COMP_COST * fmin(s_area, screen);
            if (cost < best) {
                best = cost;
                best_ns = ns;
                memcpy(cuts, c, (size_t)ns * sizeof *c);
                cuts[ns] = m;
                c_area[ns - 1] = s_area;
                c_k[ns - 1] = s_k;
                for (int i = 0; i < ns; i++) /* what each slice spares a frame */
                    gain[i] = c_area[i] - (c_area[i] * grow + CACHE_TERRAIN_COST * screen * grow) / c_k[i] -
                              CACHE_COMP_COST * fmin(c_area[i], screen);
            }
        }
    }
    *spared = total - best;
    return best < total ? best_ns : 0;
}

/* The pixel box (as screen_box) of the quad's rectangle clipped to view depths beyond the near
 * plane of b: for a quad reaching behind the eye, whose box screen_box cannot give. */
static bool clipped_box(const cu_cloud_quad *q, const float rect[4], const view_basis *b, const float *vp, int w, int h,
                        int box[4]) {
    double cy = cos(q->yaw), sy = sin(q->yaw), ct = cos(q->tilt), st = sin(q->tilt);
    cu_v3 n = cu_v3_make(ct * cy, -st, ct * sy), up = cu_v3_make(st * cy, ct, st * sy);
    cu_v3 right = cu_v3_cross(up, n);
    cu_v3 rel = cu_v3_sub(cu_v3_make(q->center[0], q->center[1], q->center[2]), b->eye);
    static const int order[4] = {0, 1, 3, 2}; /* the corners around the rectangle */
    cu_v3 in[4], out[8];
    for (int k = 0; k < 4; k++) {
        int c = order[k];
        in[k] = cu_v3_add(rel, cu_v3_add(cu_v3_scale(right, rect[c & 1 ? 2 : 0] * q->half_size[0]),
                                          cu_v3_scale(up, rect[c & 2 ? 3 : 1] * q->half_size[1])));
    }
    double zn = 1.0001 * b->near_p;
    int no = 0;
    for (int k = 0; k < 4; k++) { /* Sutherland–Hodgman against view depth >= zn */
        cu_v3 a = in[k], c = in[(k + 1) % 4];
        double za = cu_v3_dot(a, b->fwd) - zn, zc = cu_v3_dot(c, b->fwd) - zn;
        if (za >= 0) out[no++] = a;
        if ((za >= 0) != (zc >= 0)) out[no++] = cu_v3_add(a, cu_v3_scale(cu_v3_sub(c, a), za / (za - zc)));
    }
    if (no == 0) { box[0] = box[1] = box[2] = box[3] = 0; return true; }
    return pixel_box(out, no, vp, w, h, 0, box);
}

/* Draw slice k anew: its camera, the terrain's depth, the sorted quads [from, to); the other
 * slices are kept. */
static bool cache_build(const cu_frame_desc *f, const view_basis *b, int w, int h, bool rz, int k, int from, int to,
                        cu_v3 irr, float exposure) {
    cache_slice *sl = &r.cache_s[k];
    double zmin = INFINITY, zmax = -INFINITY;
    for (int j = from; j < to; j++) {
        double lo, hi;
        quad_zrange(r.inst + (size_t)j * INST_FLOATS, b->eye, b->fwd, &lo, &hi);
        zmin = fmin(zmin, lo);
        zmax = fmax(zmax, hi);
    }
    int m = to - from;
    int mx = (int)ceil(CACHE_MARGIN * w), my = (int)ceil(CACHE_MARGIN * h), tw = w + 2 * mx, th = h + 2 * my;
    if (!cu_grow((void **)&sl->quads, &sl->quads_cap, (size_t)m, sizeof *sl->quads, 64, 0) ||
        !cache_targets(tw, th, k))
        return false;
    view_basis bc = *b;
    r.cache_tx = b->tan_half * b->aspect * tw / w;
    r.cache_ty = b->tan_half * th / h;
    bc.tan_half = r.cache_ty;
    bc.aspect = r.cache_tx / r.cache_ty;
    bc.near_p = cache_near(zmin, b);
    sl->b = bc;
    sl->inv_d = slice_inv_d(bc.near_p, zmax);
    sl->n = m;
    sl->at = from;
    sl->end = to;
    sl->uses = 0;
    float vpc[16];
    basis_view_proj(&bc, rz, vpc);
    glViewport(0, 0, tw, th);
    glClearColor(0, 0, 0, 0);
    glClearDepth(rz ? 0.0 : 1.0);
    glDepthMask(GL_TRUE);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    cu_gl_mesh_info mi;
    if (!f->no_terrain && cu_gl_mesh(f->terrain, &mi)) { /* the terrain's depth, beyond the near plane */
        GLuint p = cu_gl_program(r.cache_terrain);
        glUseProgram(p);
        glUniformMatrix4fv(glGetUniformLocation(p, "u_view_proj"), 1, GL_FALSE, vpc);
        set3(p, "u_eye", b->eye.x, b->eye.y, b->eye.z);
        glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
        glDisable(GL_BLEND);
        glBindVertexArray(mi.vao);
        if (mi.chunks) {
            int chunks = r.chunks_drawn, lit = r.lit_chunks;
            long tris = r.tris_drawn;
            shadow_lookup all = {.all_lit = true};
            const GLuint progs[2] = {p, p};
            draw_chunks(&mi, &bc, vpc, progs, &all);
            r.chunks_drawn = chunks; r.lit_chunks = lit; r.tris_drawn = tris;
        } else {
            glDrawElements(GL_TRIANGLES, mi.index_count, GL_UNSIGNED_INT, NULL);
        }
        cu_gl_count_draw(1);
        glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
        glBindVertexArray(r.quad_vao);
        glBindBuffer(GL_ARRAY_BUFFER, r.inst_vbo);
    }
    glDepthMask(GL_FALSE);
    glEnable(GL_BLEND);
    /* the quads, scissored to their content in the cache's pixels; the content box, uv, and the
     * tiles their boxes touch */
    double box[4] = {1, 1, 0, 0};
    r.cache_ntx = (tw + CACHE_TILE - 1) / CACHE_TILE;
    r.cache_nty = (th + CACHE_TILE - 1) / CACHE_TILE;
    if (!cu_grow((void **)&sl->tiles, &sl->tiles_cap, (size_t)r.cache_ntx * r.cache_nty, 1, 64, 0)) return false;
    memset(sl->tiles, 0, (size_t)r.cache_ntx * r.cache_nty);
    for (int j = from; j < to; j++) {
        cache_quad *cq = &sl->quads[j - from];
        const cu_cloud_quad *q = &f->clouds[r.order[j].i];
        const float *o = r.inst + (size_t)j * INST_FLOATS;
        memcpy(cq->inst, o, sizeof cq->inst);
        quad_ids(q, cq->ids);
        quad_zrange(o, b->eye, b->fwd, &cq->zmin, &cq->zmax);
        /* the flags again in the cache's field: a quad off the frame's screen (empty there) may
         * lie in the cache's margin */
        float rect[4] = {-1, -1, 1, 1};
        int fl = r.quad_flags[j] & (QUAD_UNDER | QUAD_FADE | QUAD_MAGNIFIED);
        if (!(fl & (QUAD_UNDER | QUAD_FADE))) fl = plan_quad(q, o + 7, &bc, th, rect);
        r.quad_flags[j] = (unsigned char)fl;
        cq->flags = (unsigned char)fl;
        if (fl & QUAD_EMPTY) continue;
        int full[4], *bx = r.quad_box[j];
        static const float whole[4] = {-1, -1, 1, 1};
        if (!screen_box(q, rect, &bc, vpc, tw, th, bx)) {
            if (!clipped_box(q, rect, &bc, vpc, tw, th, bx)) { bx[0] = bx[1] = 0; bx[2] = tw; bx[3] = th; }
        } else if (screen_box(q, whole, &bc, vpc, tw, th, full) && (double)bx[2] * bx[3] < 0.9 * (double)full[2] * full[3])
            r.quad_flags[j] |= QUAD_SCISSOR;
        if (bx[2] <= 0 || bx[3] <= 0) { r.quad_flags[j] |= QUAD_EMPTY; continue; }
        for (int ty = bx[1] / CACHE_TILE; ty <= (bx[1] + bx[3] - 1) / CACHE_TILE; ty++)
            for (int tx = bx[0] / CACHE_TILE; tx <= (bx[0] + bx[2] - 1) / CACHE_TILE; tx++)
                sl->tiles[(size_t)ty * r.cache_ntx + (size_t)tx] = 1;
        box[0] = fmin(box[0], (double)bx[0] / tw);
        box[1] = fmin(box[1], (double)bx[1] / th);
        box[2] = fmax(box[2], (double)(bx[0] + bx[2]) / tw);
        box[3] = fmax(box[3], (double)(bx[1] + bx[3]) / th);
    }
    memcpy(sl->box, box, sizeof box);
    cloud_progs cpc = setup_cloud_programs(f, &bc, vpc, irr, exposure);
    draw_quads(f, &cpc, from, to);
    r.cache_fw = w;
    r.cache_fh = h;
    r.cache_frame_tan[0] = b->tan_half; r.cache_frame_tan[1] = b->aspect;
    r.cache_frame_tan[2] = b->near_p; r.cache_frame_tan[3] = b->far_p;
    return true;
}

/* Whether a cached quad lies wholly off the screen of the frame (its box there is empty). */
static bool cached_off_screen(const cache_quad *cq, const view_basis *b, const float *vp, int w, int h) {
    cu_cloud_quad q;
    memset(&q, 0, sizeof q);
    memcpy(q.center, cq->inst, sizeof q.center);
    q.half_size[0] = cq->inst[3];
    q.half_size[1] = cq->inst[4];
    q.yaw = cq->inst[5];
    q.tilt = cq->inst[6];
    static const float whole[4] = {-1, -1, 1, 1};
    int box[4];
    return (cq->flags & QUAD_EMPTY) || (screen_box(&q, whole, b, vp, w, h, box) && (box[2] <= 0 || box[3] <= 0));
}

static double angle_between(cu_v3 a, cu_v3 b) { /* exactly 0 for equal directions */
    return atan2(cu_v3_len(cu_v3_cross(a, b)), cu_v3_dot(a, b));
}

static void near_release(void) {
    if (r.near_color) glDeleteTextures(1, &r.near_color);
    if (r.near_depth) glDeleteTextures(1, &r.near_depth);
    if (r.near_fbo) glDeleteFramebuffers(1, &r.near_fbo);
    r.near_fbo = r.near_color = r.near_depth = 0;
    r.near_w = r.near_h = 0;
}

/* The low-resolution target w×h (RGBA16F premultiplied, bilinear, and a depth), bound; false when
 * it cannot be made. */
static bool near_target(int w, int h) {
    if (r.near_fbo && (r.near_w != w || r.near_h != h)) near_release();
    if (!r.near_fbo) {
        r.near_color = cache_texture(w, h, false);
        glBindTexture(GL_TEXTURE_2D, r.near_color);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
        glBindTexture(GL_TEXTURE_2D, 0);
        r.near_depth = cache_texture(w, h, true);
        glGenFramebuffers(1, &r.near_fbo);
        glBindFramebuffer(GL_FRAMEBUFFER, r.near_fbo);
        glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, r.near_color, 0);
        glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_TEXTURE_2D, r.near_depth, 0);
        r.near_w = w;
        r.near_h = h;
        if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
            CU_WARN(TAG, "near-cloud target %dx%d incomplete: clouds drawn directly", w, h);
            near_release();
            return false;
        }
    }
    glBindFramebuffer(GL_FRAMEBUFFER, r.near_fbo);
    return true;
}

/* Whether sorted quad j may be drawn at 1/div of the frame's resolution (draw_direct): empty, or
 * seen everywhere at no more than NEAR_LOD mip levels above level 0 of its layers in use (a texel
 * spans at least 2^-NEAR_LOD pixels of the frame; the bound of plan_quad: a pixel covers at most
 * d²/D · 2 tan(fov/2) / height metres of the quad's plane). At the lower resolution the layers are
 * filtered as ever (mip-mapped): what is lost is the detail finer than div pixels, which soft
 * cloud layers whose texels span half a pixel or more hardly have (NEAR_LOD 1: measured on the
 * bench, docs/sky_scale.md §5 "Near quads"; 0.5 left too few quads to pay). */
#define NEAR_LOD 1.0
static bool near_ok(const cu_frame_desc *f, int j, const view_basis *b, int vp_h) {
    int fl = r.quad_flags[j];
    if (fl & QUAD_EMPTY) return true;
    if (fl & QUAD_FADE) return false;
    if (fl & QUAD_MAGNIFIED) return true;
    const cu_cloud_quad *q = &f->clouds[r.order[j].i];
    const float *o = r.inst + (size_t)j * INST_FLOATS;
    cu_v3 rel = cu_v3_sub(cu_v3_make(q->center[0], q->center[1], q->center[2]), b->eye), pc[4];
    double cy = cos(q->yaw), sy = sin(q->yaw), ct = cos(q->tilt), st = sin(q->tilt);
    cu_v3 n = cu_v3_make(ct * cy, -st, ct * sy);
    double D = fabs(cu_v3_dot(n, rel)), d2max = 0;
    for (int k = 0; k < 4; k++) {
        pc[k] = cu_v3_sub(quad_corner(o, k), b->eye);
        d2max = fmax(d2max, cu_v3_dot(pc[k], pc[k]));
    }
    if (!(D > 1e-6 * sqrt(d2max))) return false;
    double rho = d2max / D * 2.0 * b->tan_half / (vp_h > 0 ? vp_h : 1);
    for (int k = 0; k < CU_CLOUD_LAYERS; k++) {
        cu_gl_texture_info_t ti;
        if (o[7 + k] == 0.0f || !cu_gl_texture_info(q->layers[k], &ti)) continue;
        double tex_m = fmin(2.0 * q->half_size[0] / ti.width, 2.0 * q->half_size[1] / ti.height);
        if (!(tex_m > 0 && log2(rho / tex_m) <= NEAR_LOD)) return false;
    }
    return true;
}

/* The direct quads [from, to) of a frame (docs/sky_scale.md §5 "Near quads"): with div > 1 (a
 * moving camera that uses the cache), each run of quads whose texels span half a pixel or more
 * everywhere (near_ok) where the lower resolution pays (it spares 1 − 1/div² of their boxes'
 * pixels, against a composite over the 64-pixel tiles their boxes touch and the depth's copy) is
 * drawn into a target 1/div the frame's size — premultiplied "over" from clear, with the frame's
 * depth (the terrain) copied down, one sample per pixel, for occlusion — and composited upsampled
 * (bilinear) in its place of the back-to-front order, depth-tested at a plane in front of all its
 * quads (a hill nearer than every one of them hides the run at the frame's resolution); the other
 * quads are drawn as they are. *depth_copied: whether the target already holds this frame's depth. */
static void draw_direct(const cu_frame_desc *f, const cloud_progs *cp, const view_basis *b, int w, int h, bool rz,
                        GLuint fbo, int from, int to, int div, bool *depth_copied) {
    double screen = (double)w * h;
    int ntx = (w + CACHE_TILE - 1) / CACHE_TILE, nty = (h + CACHE_TILE - 1) / CACHE_TILE, j = from;
    float vp[16];
    basis_view_proj(b, rz, vp);
    while (div > 1 && j < to &&
           cu_grow((void **)&r.near_tiles, &r.near_tiles_cap, (size_t)ntx * nty, 1, 64, 0)) {
        if (!near_ok(f, j, b, h)) { j++; continue; }
        int e = j;
        double area = 0, zmin = INFINITY;
        memset(r.near_tiles, 0, (size_t)ntx * nty);
        for (; e < to && near_ok(f, e, b, h); e++) { /* the run, the tiles its boxes touch, its nearest depth */
            if (r.quad_flags[e] & QUAD_EMPTY) continue;
            area += r.quad_area[e];
            zmin = fmin(zmin, quad_zmin(r.inst + (size_t)e * INST_FLOATS, b->eye, b->fwd));
            int bx[4] = {0, 0, w, h};
            if (r.quad_flags[e] & QUAD_SCISSOR) memcpy(bx, r.quad_box[e], sizeof bx);
            else {
                static const float whole[4] = {-1, -1, 1, 1};
                int sb[4];
                if (screen_box(&f->clouds[r.order[e].i], whole, b, vp, w, h, sb)) memcpy(bx, sb, sizeof bx);
            }
            if (bx[2] <= 0 || bx[3] <= 0) continue;
            for (int ty = bx[1] / CACHE_TILE; ty <= (bx[1] + bx[3] - 1) / CACHE_TILE && ty < nty; ty++)
                for (int tx = bx[0] / CACHE_TILE; tx <= (bx[0] + bx[2] - 1) / CACHE_TILE && tx < ntx; tx++)
                    r.near_tiles[(size_t)ty * ntx + (size_t)tx] = 1;
        }
        double tiles = 0;
        for (size_t k = 0; k < (size_t)ntx * nty; k++) tiles += r.near_tiles[k];
        tiles *= (double)CACHE_TILE * CACHE_TILE;
        /* it pays where it spares more than its composite (over the tiles) and the depth's copy */
        if (!(area * (1 - 1.0 / (div * div)) > CACHE_COMP_COST * fmin(tiles, screen) + (*depth_copied ? 0 : 0.05 * screen))) {
            j = e;
            continue;
        }
        int nw = (w + div - 1) / div, nh = (h + div - 1) / div;
        if (!near_target(nw, nh)) break;
        if (j > from) { /* the quads before the run, as they are */
            glBindFramebuffer(GL_FRAMEBUFFER, fbo);
            draw_quads(f, cp, from, j);
            glBindFramebuffer(GL_FRAMEBUFFER, r.near_fbo);
        }
        glViewport(0, 0, nw, nh);
        if (!*depth_copied) { /* the frame's depth, one sample per target pixel (a blit costs llvmpipe ~10 ms) */
            GLint type = 0, tex = 0, func = GL_LESS;
            glBindFramebuffer(GL_READ_FRAMEBUFFER, fbo);
            glGetFramebufferAttachmentParameteriv(GL_READ_FRAMEBUFFER, GL_DEPTH_ATTACHMENT,
                                                  GL_FRAMEBUFFER_ATTACHMENT_OBJECT_TYPE, &type);
            if (type == GL_TEXTURE)
                glGetFramebufferAttachmentParameteriv(GL_READ_FRAMEBUFFER, GL_DEPTH_ATTACHMENT,
                                                      GL_FRAMEBUFFER_ATTACHMENT_OBJECT_NAME, &tex);
            if (tex) {
                glBindFramebuffer(GL_FRAMEBUFFER, r.near_fbo);
                GLuint p = cu_gl_program(r.near_depth_copy);
                glUseProgram(p);
                glUniform1f(glGetUniformLocation(p, "u_ndc_z"), 0.0f);
                glUniform1i(glGetUniformLocation(p, "u_div"), div);
                glActiveTexture(GL_TEXTURE0);
                glBindTexture(GL_TEXTURE_2D, (GLuint)tex);
                glUniform1i(glGetUniformLocation(p, "u_depth"), 0);
                glGetIntegerv(GL_DEPTH_FUNC, &func);
                glDepthFunc(GL_ALWAYS);
                glDepthMask(GL_TRUE);
                glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
                glBindVertexArray(r.empty_vao);
                glDrawArrays(GL_TRIANGLES, 0, 3);
                cu_gl_count_draw(1);
                glBindVertexArray(r.quad_vao);
                glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
                glDepthMask(GL_FALSE);
                glDepthFunc((GLenum)func);
            } else {
                glBlitFramebuffer(0, 0, w, h, 0, 0, nw, nh, GL_DEPTH_BUFFER_BIT, GL_NEAREST);
                glBindFramebuffer(GL_FRAMEBUFFER, r.near_fbo);
            }
            *depth_copied = true;
        }
        glClearColor(0, 0, 0, 0);
        glClear(GL_COLOR_BUFFER_BIT);
        for (int k = j; k < e; k++) /* the scissor boxes in the target's pixels */
            if ((r.quad_flags[k] & (QUAD_SCISSOR | QUAD_EMPTY)) == QUAD_SCISSOR) {
                int *bx = r.quad_box[k];
                int a0 = bx[0] * nw / w, b0 = bx[1] * nh / h;
                int a1 = ((bx[0] + bx[2]) * nw + w - 1) / w, b1 = ((bx[1] + bx[3]) * nh + h - 1) / h;
                bx[0] = a0; bx[1] = b0; bx[2] = a1 - a0; bx[3] = b1 - b0;
            }
        draw_quads(f, cp, j, e);
        glBindFramebuffer(GL_FRAMEBUFFER, fbo);
        glViewport(0, 0, w, h);
        /* the composite: bilinear (the texture's filter) at the pixel's place, over the touched
         * tiles, depth-tested at a plane in front of all the run's quads */
        GLuint p = cu_gl_program(r.cache_comp);
        glUseProgram(p);
        double plane = zmin > 2 * b->near_p && isfinite(zmin) ? 0.999 * zmin : 1.001 * b->near_p;
        glUniform1f(glGetUniformLocation(p, "u_ndc_z"), (float)ndc_of_depth(b, rz, plane));
        const float m3[9] = {1.0f / w, 0, 0, 0, 1.0f / h, 0, 0, 0, 1}; /* column-major: u = x / w, v = y / h */
        glUniformMatrix3fv(glGetUniformLocation(p, "u_reproj"), 1, GL_FALSE, m3);
        glUniform1i(glGetUniformLocation(p, "u_aligned"), 0);
        glUniform3f(glGetUniformLocation(p, "u_scale"), 1, 1, 1);
        glUniform2i(glGetUniformLocation(p, "u_offset"), 0, 0);
        glActiveTexture(GL_TEXTURE0);
        glBindTexture(GL_TEXTURE_2D, r.near_color);
        glUniform1i(glGetUniformLocation(p, "u_cache"), 0);
        glBindVertexArray(r.empty_vao);
        glEnable(GL_SCISSOR_TEST);
        for (int ty = 0; ty < nty; ty++)
            for (int tx = 0; tx < ntx;) {
                if (!r.near_tiles[(size_t)ty * ntx + (size_t)tx]) { tx++; continue; }
                int t0 = tx;
                while (tx < ntx && r.near_tiles[(size_t)ty * ntx + (size_t)tx]) tx++;
                glScissor(t0 * CACHE_TILE, ty * CACHE_TILE, (tx - t0) * CACHE_TILE, CACHE_TILE);
                glDrawArrays(GL_TRIANGLES, 0, 3);
                cu_gl_count_draw(1);
            }
        glDisable(GL_SCISSOR_TEST);
        glBindVertexArray(r.quad_vao);
        r.cstats.near_low += e - j;
        from = j = e;
    }
    glBindFramebuffer(GL_FRAMEBUFFER, fbo);
    glViewport(0, 0, w, h);
    draw_quads(f, cp, from, to);
}

static void draw_clouds(const cu_frame_desc *f, const view_basis *b, const float *vp, int vp_w, int vp_h, cu_v3 irr,
                        float exposure, GLuint fbo, bool rz, bool direct, uint32_t target_id) {
    int n = f->cloud_count;
    memset(&r.cstats, 0, sizeof r.cstats);
    r.frame_no++;
    bool follows = r.prev_ok && r.prev_target == target_id && r.prev_w == vp_w && r.prev_h == vp_h;
    double eye_speed = cu_v3_len(cu_v3_sub(b->eye, r.prev_b.eye));
    double turn = follows ? angle_between(b->fwd, r.prev_b.fwd) + angle_between(b->up, r.prev_b.up) : INFINITY;
    r.prev_ok = true;
    r.prev_target = target_id;
    r.prev_w = vp_w;
    r.prev_h = vp_h;
    r.prev_b = *b;
    if (n <= 0 || !f->clouds) return;
    if (!cu_grow((void **)&r.order, &r.order_cap, (size_t)n, sizeof *r.order, 64, 0) ||
        !cu_grow((void **)&r.inst, &r.inst_host_cap, (size_t)n * INST_FLOATS, sizeof(float), 64, 0) ||
        !cu_grow((void **)&r.quad_flags, &r.flags_cap, (size_t)n, 1, 64, 0) ||
        !cu_grow((void **)&r.quad_box, &r.box_cap, (size_t)n, sizeof *r.quad_box, 64, 0) ||
        !cu_grow((void **)&r.quad_area, &r.area_cap, (size_t)n, sizeof *r.quad_area, 64, 0))
        return;
    for (int i = 0; i < n; i++) {
        const cu_cloud_quad *q = &f->clouds[i];
        double dx = q->center[0] - b->eye.x, dy = q->center[1] - b->eye.y, dz = q->center[2] - b->eye.z;
        r.order[i] = (struct sort_item){(float)(dx * dx + dy * dy + dz * dz), i};
    }
    qsort(r.order, (size_t)n, sizeof *r.order, cmp_far_first);
    double full_area = 0, drawn_area = 0;
    for (int j = 0; j < n; j++) {
        const cu_cloud_quad *q = &f->clouds[r.order[j].i];
        float *o = r.inst + (size_t)j * INST_FLOATS;
        memcpy(o, q->center, 3 * sizeof(float));
        o[3] = q->half_size[0];
        o[4] = q->half_size[1];
        o[5] = q->yaw;
        o[6] = q->tilt;
        for (int k = 0; k < CU_CLOUD_LAYERS; k++) o[7 + k] = cu_gl_texture(q->layers[k]) ? q->weights[k] : 0.0f;
        o[11] = q->under_rotation;
        bool fading = false;
        for (int k = 0; k < CU_CLOUD_LAYERS; k++) {
            float fk = q->fade[k] > 0 && o[7 + k] != 0.0f && cu_gl_texture(q->prev[k]) ? fminf(q->fade[k], 1.0f) : 0.0f;
            o[12 + k] = fk;
            fading |= fk > 0;
        }
        float rect[4];
        /* a cross-fading quad draws all of itself with every fetch (a short while, a few quads) */
        int fl = fading ? QUAD_FADE : plan_quad(q, o + 7, b, vp_h, rect);
        /* a scissor box where it spares at least a tenth of the quad's own box */
        int full[4], *bx = r.quad_box[j];
        static const float whole[4] = {-1, -1, 1, 1};
        r.quad_area[j] = (double)vp_w * vp_h; /* unknown: the screen */
        if (!(fl & (QUAD_EMPTY | QUAD_UNDER | QUAD_FADE)) && screen_box(q, whole, b, vp, vp_w, vp_h, full) &&
            screen_box(q, rect, b, vp, vp_w, vp_h, bx)) {
            double fa = (double)full[2] * full[3], ta = (double)bx[2] * bx[3];
            if (ta <= 0) fl |= QUAD_EMPTY;
            else if (ta < 0.9 * fa) fl |= QUAD_SCISSOR | (fa - ta > SPLIT_PX ? QUAD_SPLIT : 0);
            full_area += fa;
            drawn_area += (fl & QUAD_EMPTY) ? 0 : (fl & QUAD_SCISSOR) ? ta : fa;
            r.quad_area[j] = (fl & QUAD_EMPTY) ? 0 : (fl & QUAD_SCISSOR) ? ta : fa;
        } else if ((fl & QUAD_EMPTY) || (!(fl & QUAD_FADE) && screen_box(q, whole, b, vp, vp_w, vp_h, full))) {
            r.quad_area[j] = (fl & QUAD_EMPTY) ? 0 : (double)full[2] * full[3];
        }
        r.quad_flags[j] = (unsigned char)fl;
        r.cstats.quads++;
        r.cstats.empty += (fl & QUAD_EMPTY) != 0;
        r.cstats.three_fetch += !(fl & (QUAD_UNDER | QUAD_FADE));
        r.cstats.magnified += (fl & (QUAD_MAGNIFIED | QUAD_EMPTY)) == QUAD_MAGNIFIED;
        r.cstats.scissored += (fl & (QUAD_SCISSOR | QUAD_EMPTY)) == QUAD_SCISSOR;
    }
    r.cstats.area_fraction = full_area > 0 ? drawn_area / full_area : 1;

    /* the far-cloud cache: reuse its slices, make one, or draw every quad directly */
    int nbuild = 0, bcut[2] = {0, 0}, bpos = 0;
    /* A scene whose layers mix their light draws the cache for unit light and scales it in the
     * composite (the colour is linear in irradiance × exposure), so a sun whose colour or
     * intensity changes every frame keeps the cache; split layers draw it with their light. */
    bool unit = !f->cloud_split;
    float irr_f[3] = {(float)irr.x, (float)irr.y, (float)irr.z};
    float key_exposure = unit ? 1.0f : exposure;
    float scale[3] = {irr_f[0] * exposure, irr_f[1] * exposure, irr_f[2] * exposure};
    if (unit) irr_f[0] = irr_f[1] = irr_f[2] = 1.0f;
    else scale[0] = scale[1] = scale[2] = 1.0f;
    double amb[7] = {f->cloud_split ? 1 : 0, f->cloud_sky[0], f->cloud_sky[1], f->cloud_sky[2],
                     f->cloud_ground[0], f->cloud_ground[1], f->cloud_ground[2]};
    if (!f->cloud_split) memset(amb, 0, sizeof amb); /* a mixed scene's layers ignore them */
    bool use_cache = !r.exact_only && !r.cache_desc.off; /* an exact frame keeps the slices for the next */
    if (use_cache) {
        const double frame_tan[4] = {b->tan_half, b->aspect, b->near_p, b->far_p};
        bool key = r.cache_ns > 0 && r.cache_target == target_id && r.cache_direct == direct && r.cache_rz == rz &&
                   r.cache_exposure == key_exposure && !memcmp(r.cache_irr, irr_f, sizeof irr_f) &&
                   !memcmp(r.cache_amb, amb, sizeof amb) && r.cache_fw == vp_w &&
                   r.cache_fh == vp_h && !memcmp(r.cache_frame_tan, frame_tan, sizeof frame_tan);
        double ppr = pixels_per_radian(b, vp_h);
        /* Each slice holds on its own: its quads, in order, among this frame's, from the first of
         * them on this screen (found at or after the end of the last slice that holds): a quad of
         * either list that the other lacks must be off this frame's screen (one culled or entering
         * the source's view cone beyond the frame) or empty. The quads between the slices that
         * hold (those of a slice that failed among them) are drawn directly in their place. */
        int j = 0, held = 0;
        bool hold[CACHE_SLICES] = {false}, all_still = true;
        for (int k = 0; key && k < r.cache_ns; k++) {
            cache_slice *sl = &r.cache_s[k];
            cu_v3 t = cu_v3_sub(b->eye, sl->b.eye);
            double em = cu_v3_len(t), g = 0, plane = 0, zcur = INFINITY;
            cache_reproj(sl, b, vp_w, vp_h, sl->M);
            bool ok = cache_covers(sl, b, vp_w, vp_h, sl->M, &g) &&
                      plane_err(sl->b.near_p, sl->inv_d, em) * ppr <= cache_px();
            int anchor = -1, at = -1;
            for (int c = 0; ok && c < sl->n && anchor < 0; c++)
                if (!cached_off_screen(&sl->quads[c], b, vp, vp_w, vp_h)) anchor = c;
            for (int jj = j; ok && anchor >= 0 && jj < n && at < 0; jj++) {
                uint32_t ids[CACHE_IDS];
                quad_ids(&f->clouds[r.order[jj].i], ids);
                if (cache_quad_matches(&sl->quads[anchor], r.inst + (size_t)jj * INST_FLOATS, ids, r.quad_flags[jj], sl,
                                       b->eye, em, ppr))
                    at = jj;
            }
            ok = ok && at >= 0;
            int jj = at, lj = at;
            for (int c = anchor; ok && c < sl->n; c++) {
                const cache_quad *cq = &sl->quads[c];
                bool matched = false;
                while (jj < n) {
                    uint32_t ids[CACHE_IDS];
                    const float *o = r.inst + (size_t)jj * INST_FLOATS;
                    quad_ids(&f->clouds[r.order[jj].i], ids);
                    if (cache_quad_matches(cq, o, ids, r.quad_flags[jj], sl, b->eye, em, ppr)) {
                        zcur = fmin(zcur, quad_zmin(o, b->eye, b->fwd));
                        matched = true;
                        lj = ++jj;
                        break;
                    }
                    if (r.quad_area[jj] != 0) break; /* on screen: it must be matched, or c be off screen */
                    jj++;
                }
                if (!matched) ok = cached_off_screen(cq, b, vp, vp_w, vp_h);
            }
            if (ok && sl->b.near_p <= b->near_p) { /* quads about the eye: only the very view it was made for */
                plane = 1.001 * b->near_p;
                ok = g >= 1 - 1e-9 && em == 0;
            } else if (ok) { /* the composite's plane: behind every terrain point the slice left out, before its quads */
                plane = (sl->b.near_p - cu_v3_dot(t, sl->b.fwd)) / g;
                ok = plane <= 0.999 * zcur && plane > 2 * b->near_p;
            }
            if (!ok) continue;
            hold[k] = true;
            held++;
            sl->plane = plane;
            sl->at = at;
            sl->end = lj;
            j = lj;
            all_still &= sl->still;
        }
        /* a camera that has just stopped may make one at once, and a still camera makes the cache
         * again once if it was made while moving (it may have left near quads out or cut slices) */
        bool still = follows && eye_speed == 0 && turn == 0;
        if (still && !r.prev_still) r.cache_next_build = 0;
        r.prev_still = still;
        if (held > 0 && still && !all_still) {
            int k0 = 0;
            while (!hold[k0]) k0++;
            if (held > 1 || r.cache_s[k0].at > 0 || r.cache_s[k0].end < n) {
                memset(hold, 0, sizeof hold);
                held = 0;
            }
        }
        /* the slices that hold first, in order; the others keep their textures for the next */
        cache_slice keep[CACHE_SLICES];
        int nk = 0;
        for (int k = 0; k < r.cache_ns; k++)
            if (hold[k]) {
                r.cache_s[k].uses++;
                keep[nk++] = r.cache_s[k];
            }
        for (int k = 0; k < r.cache_ns; k++)
            if (!hold[k]) {
                if (r.cache_s[k].uses == 0) r.cache_unused = true;
                keep[nk++] = r.cache_s[k];
            }
        memcpy(r.cache_s, keep, (size_t)nk * sizeof *keep);
        r.cache_ns = held;
        /* at most one slice made a frame: of the runs of quads drawn directly (before, between and
         * after the slices that hold), the slice the cost model finds sparing the most (a cache
         * begins only where its plan spares a tenth of the frame; a slice added to it where it
         * spares anything) */
        int max_s = r.cache_desc.slices > 0 && r.cache_desc.slices < CACHE_SLICES ? r.cache_desc.slices : CACHE_SLICES;
        if (follows && r.frame_no >= r.cache_next_build && held < max_s) {
            int frames = r.cache_desc.reuse_frames > 0 ? r.cache_desc.reuse_frames : 8;
            r.cache_nf = cache_near_factor(b, eye_speed, turn, frames);
            double best = 0, frame_total = 0;
            for (int jq = 0; jq < n; jq++) frame_total += r.quad_area[jq];
            for (int g = 0; g <= held; g++) {
                int ga = g ? r.cache_s[g - 1].end : 0, gb = g < held ? r.cache_s[g].at : n;
                int cuts[CACHE_SLICES + 1];
                double gain[CACHE_SLICES], spared = 0;
                int ns = cache_plan(ga, gb, b, vp_w, vp_h, eye_speed, turn, max_s - held, cuts, gain, &spared);
                if (!held && spared < 0.1 * frame_total) ns = 0; /* a first cache must spare a tenth of the frame */
                for (int i = 0; i < ns; i++)
                    if (gain[i] > best) {
                        best = gain[i];
                        bcut[0] = cuts[i];
                        bcut[1] = cuts[i + 1];
                        bpos = g;
                        nbuild = 1;
                    }
            }
        }
    }

    glBindVertexArray(r.quad_vao);
    glBindBuffer(GL_ARRAY_BUFFER, r.inst_vbo);
    if ((size_t)n > r.inst_cap) r.inst_cap = (size_t)n;
    glBufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(r.inst_cap * INST_FLOATS * sizeof(float)), NULL, GL_STREAM_DRAW);
    glBufferSubData(GL_ARRAY_BUFFER, 0, (GLsizeiptr)((size_t)n * INST_FLOATS * sizeof(float)), r.inst);
    glEnable(GL_BLEND);
    glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA); /* premultiplied "over" */
    glDepthMask(GL_FALSE);
    if (nbuild > 0) {
        /* a slice that was never reused delays the next one */
        r.cache_fails = r.cache_made && r.cache_unused ? (r.cache_fails < 4 ? r.cache_fails + 1 : 4) : 0;
        r.cache_unused = false;
        cu_v3 build_irr = unit ? cu_v3_make(1, 1, 1) : irr;
        /* the new slice takes its place in the order, with the textures of a slice no longer held */
        cache_slice spare = r.cache_s[r.cache_ns];
        memmove(&r.cache_s[bpos + 1], &r.cache_s[bpos], (size_t)(r.cache_ns - bpos) * sizeof spare);
        r.cache_s[bpos] = spare;
        int ns = ++r.cache_ns;
        if (!cache_build(f, b, vp_w, vp_h, rz, bpos, bcut[0], bcut[1], build_irr, key_exposure)) {
            r.cache_ns = 0; /* the slices' textures are gone */
        } else {
            cache_slice *sl = &r.cache_s[bpos];
            r.cache_ns = ns; /* (textures of another size were dropped only where none held) */
            sl->still = r.prev_still;
            cache_reproj(sl, b, vp_w, vp_h, sl->M);
            sl->plane = sl->b.near_p > b->near_p ? sl->b.near_p : 1.001 * b->near_p;
            r.cstats.cache_builds++;
            r.cache_made = true;
            r.cache_next_build = r.frame_no + (r.cache_fails ? (1L << r.cache_fails) : 0);
            r.cache_target = target_id;
            r.cache_direct = direct;
            r.cache_rz = rz;
            r.cache_exposure = key_exposure;
            memcpy(r.cache_irr, irr_f, sizeof irr_f);
            memcpy(r.cache_amb, amb, sizeof amb);
        }
        glBindFramebuffer(GL_FRAMEBUFFER, fbo);
        glViewport(0, 0, vp_w, vp_h);
    }
    cloud_progs cp = setup_cloud_programs(f, b, vp, irr, exposure);
    /* back to front: the quads before each slice directly, the slice, and the quads after the last */
    int pos = 0, ncomp = use_cache ? r.cache_ns : 0;
    /* the near quads at a lower resolution: only on frames of a moving eye that use the cache (never a
     * first frame of a view, a jump, a still or only turning camera) */
    int div = !ncomp || !follows || eye_speed == 0 || r.cache_desc.near_div < 2 ? 1 : r.cache_desc.near_div;
    bool depth_copied = false;
    for (int k = 0; k < ncomp; k++) {
        cache_slice *sl = &r.cache_s[k];
        if (sl->at > pos) draw_direct(f, &cp, b, vp_w, vp_h, rz, fbo, pos, sl->at, div, &depth_copied);
        cache_composite(sl, b, vp_w, vp_h, rz, sl->plane, sl->M, scale);
        r.cstats.cached += sl->end - sl->at;
        pos = sl->end;
    }
    r.cstats.cache_slices = ncomp;
    draw_direct(f, &cp, b, vp_w, vp_h, rz, fbo, pos, n, div, &depth_copied);
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);
    glActiveTexture(GL_TEXTURE0);
    glBindVertexArray(0);
}

void cu_renderer_set_cloud_cache(const cu_cloud_cache_desc *d) {
    cu_cloud_cache_desc z = {0};
    r.cache_desc = d ? *d : z;
    r.cache_ns = 0;
}

bool cu_renderer_set_shortcuts(bool on) {
    bool was = !r.exact_only;
    r.exact_only = !on;
    return was;
}

cu_renderer_cloud_stats cu_renderer_last_clouds(void) { return r.cstats; }

cu_status cu_renderer_draw(cu_target target, int w, int h, const cu_frame_desc *f, cu_error *err) {
    if (!r.live) {
        cu_error_set(err, CU_EXIT_IO, "GFX: renderer not set up");
        return CU_EXIT_IO;
    }
    bool window = target.id == 0;
    if (window) {
        int tw = 0, th = 0;
        if (!cu_gfx_target_size(r.window_target, &tw, &th) || tw != w || th != h) {
            cu_gfx_target_destroy(r.window_target);
            r.window_target = cu_gfx_target_make(w, h);
        }
        target = r.window_target;
    }
    cu_gl_target_info t;
    if (!cu_gl_target(target, &t)) {
        cu_error_set(err, CU_EXIT_IO, "GFX: draw: invalid target (%dx%d)", w, h);
        return CU_EXIT_IO;
    }
    w = t.width;
    h = t.height;
    bool rz = cu_gfx_query_reversed_z();
    view_basis b = make_basis(&f->view, w, h);
    float vp[16];
    basis_view_proj(&b, rz, vp);
    cu_v3 sun = cu_v3_norm(cu_v3_from(f->sun_direction));
    if (cu_v3_len(sun) == 0) sun = cu_v3_make(0, 1, 0);
    cu_v3 irr = cu_v3_from(f->sun_irradiance);
    if (irr.x == 0 && irr.y == 0 && irr.z == 0) irr = cu_v3_make(1, 1, 1);
    float exposure = (float)(f->exposure > 0 ? f->exposure : 1.0);
    /* A direct frame: opaque (the sky fills what the terrain leaves), so the 8-bit target can be
     * drawn straight: each shader multiplies by the exposure, GL_FRAMEBUFFER_SRGB encodes on write
     * and blends the clouds in linear colour. That saves the RGBA16F target (twice the bytes per
     * pixel to clear and write) and the full-screen present pass, which cost llvmpipe as much as
     * the sky. Frames with transparent parts (no sky) or a flat background (tests reading the
     * float colour) take the HDR path, whose present pass un-premultiplies. */
    bool direct = t.direct && !f->no_sky && !f->use_background && !f->hdr;
    float shade_exposure = direct ? exposure : 1.0f;

    cu_gl_frame_draws_reset();
    r.chunks_drawn = 0;
    r.tris_drawn = 0;
    update_sky_lut(&f->sky, sun);
    glBindFramebuffer(GL_FRAMEBUFFER, direct ? t.ldr_fbo : t.hdr_fbo);
    cu_gl_target_set_hdr_valid(target, !direct);
    if (direct) glEnable(GL_FRAMEBUFFER_SRGB);
    else glDisable(GL_FRAMEBUFFER_SRGB);
    glViewport(0, 0, w, h);
    glDisable(GL_BLEND);
    glDisable(GL_CULL_FACE);
    if (rz) glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE);
    if (f->use_background)
        glClearColor(f->background[0], f->background[1], f->background[2], f->background[3]);
    else
        glClearColor(0, 0, 0, 0);
    glClearDepth(rz ? 0.0 : 1.0);
    glDepthMask(GL_TRUE);
    /* a direct frame writes every pixel (terrain, then the sky wherever the terrain left the far
     * depth), so only the depth needs clearing: one full-screen write fewer */
    glClear(direct ? GL_DEPTH_BUFFER_BIT : GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);

    glEnable(GL_DEPTH_TEST);
    glDepthFunc(rz ? GL_GREATER : GL_LESS);

    cu_gl_mesh_info m;
    if (!f->no_terrain && cu_gl_mesh(f->terrain, &m)) { /* 1. terrain */
        GLuint sh = cu_gl_texture(f->shadow);
        double ex = f->shadow_extent[0], ez = f->shadow_extent[1];
        if (!sh || !(ex > 0) || !(ez > 0)) { sh = r.white; ex = ez = 1; }
        /* Two programs: with the shadow fetch, and without it (the same colours: shade × 1.0 +
         * rest) for whatever the shadow map leaves wholly lit (draw_chunks, lit_chunk) */
        GLuint progs[2] = {cu_gl_program(r.terrain), cu_gl_program(r.terrain_lit)};
        for (int v = 0; v < 2; v++) {
            GLuint p = progs[v];
            glUseProgram(p);
            glUniformMatrix4fv(glGetUniformLocation(p, "u_view_proj"), 1, GL_FALSE, vp);
            set3(p, "u_eye", b.eye.x, b.eye.y, b.eye.z);
            set3(p, "u_sun", sun.x, sun.y, sun.z);
            set3(p, "u_irradiance", irr.x, irr.y, irr.z);
            glUniform1f(glGetUniformLocation(p, "u_exposure"), shade_exposure);
            set_sky(p, &f->sky);
            bind_sky_lut(p);
            glUniform1f(glGetUniformLocation(p, "u_height"), (float)(f->terrain_height > 0 ? f->terrain_height : 400.0));
            glUniform1i(glGetUniformLocation(p, "u_shadow"), 0);
            glUniform2f(glGetUniformLocation(p, "u_shadow_origin"), (float)f->shadow_origin[0], (float)f->shadow_origin[1]);
            glUniform2f(glGetUniformLocation(p, "u_shadow_extent"), (float)ex, (float)ez);
        }
        if (!m.has_colors) glVertexAttrib3f(2, 0.18f, 0.18f, 0.18f);
        glActiveTexture(GL_TEXTURE0);
        glBindTexture(GL_TEXTURE_2D, sh);
        shadow_lookup sl = {.all_lit = sh == r.white, .origin = {f->shadow_origin[0], f->shadow_origin[1]},
                            .extent = {ex, ez}};
        if (!sl.all_lit && !cu_gl_texture_info(f->shadow, &sl.tex)) sl.tex.ones = NULL;
        if (r.exact_only) { sl.all_lit = false; sl.tex.ones = NULL; }
        glBindVertexArray(m.vao);
        if (m.chunks)
            draw_chunks(&m, &b, vp, progs, &sl);
        else {
            glUseProgram(progs[sl.all_lit ? 1 : 0]);
            glDrawElements(GL_TRIANGLES, m.index_count, GL_UNSIGNED_INT, NULL);
            r.chunks_drawn = 1;
            r.tris_drawn = m.index_count / 3;
        }
        cu_gl_count_draw(1);
        glBindVertexArray(0);
    }

    if (!f->no_sky && !f->use_background) { /* 2. sky, behind the terrain (depth test at the far plane) */
        glDepthFunc(rz ? GL_GEQUAL : GL_LEQUAL);
        glDepthMask(GL_FALSE);
        GLuint p = cu_gl_program(r.sky);
        glUseProgram(p);
        glUniform1f(glGetUniformLocation(p, "u_far_z"), rz ? 0.0f : 1.0f);
        glUniform1f(glGetUniformLocation(p, "u_exposure"), shade_exposure);
        glUniform2i(glGetUniformLocation(p, "u_grid"), SKY_GX, SKY_GY);
        /* the horizon's row on screen: fwd.y + v·tan(fov/2)·up.y = 0 (no roll: right.y = 0) */
        double hv = fabs(b.up.y) > 1e-9 ? -b.fwd.y / (b.tan_half * b.up.y) : 10.0;
        glUniform1f(glGetUniformLocation(p, "u_horizon_y"), (float)(fabs(hv) < 10.0 ? hv : 10.0));
        glUniform1i(glGetUniformLocation(p, "u_encode"), direct ? 1 : 0);
        if (direct) glDisable(GL_FRAMEBUFFER_SRGB); /* encoded per vertex (sky.vert) */
        cu_v3 cr = cu_v3_scale(b.right, b.tan_half * b.aspect), cu = cu_v3_scale(b.up, b.tan_half);
        set3(p, "u_cam_right", cr.x, cr.y, cr.z);
        set3(p, "u_cam_up", cu.x, cu.y, cu.z);
        set3(p, "u_cam_fwd", b.fwd.x, b.fwd.y, b.fwd.z);
        set3(p, "u_sun", sun.x, sun.y, sun.z);
        set3(p, "u_irradiance", irr.x, irr.y, irr.z);
        bind_sky_lut(p);
        glBindVertexArray(r.sky_vao);
        glDrawElements(GL_TRIANGLES, SKY_GX * SKY_GY * 6, GL_UNSIGNED_SHORT, NULL);
        cu_gl_count_draw(1);
        if (direct) glEnable(GL_FRAMEBUFFER_SRGB);
        glDepthMask(GL_TRUE);
        glDepthFunc(rz ? GL_GREATER : GL_LESS);
    }

    draw_clouds(f, &b, vp, w, h, irr, shade_exposure, direct ? t.ldr_fbo : t.hdr_fbo, rz, direct, target.id); /* 3. clouds */

    glDisable(GL_DEPTH_TEST);
    glDisable(GL_FRAMEBUFFER_SRGB);
    if (rz) glClipControl(GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE);
    if (!direct) { /* 4. present into the 8-bit copy: raw bytes (GL_FRAMEBUFFER_SRGB off) */
        glBindFramebuffer(GL_FRAMEBUFFER, t.ldr_fbo);
        glViewport(0, 0, w, h);
        GLuint p = cu_gl_program(r.present);
        glUseProgram(p);
        glActiveTexture(GL_TEXTURE0);
        glBindTexture(GL_TEXTURE_2D, t.hdr_color);
        glUniform1i(glGetUniformLocation(p, "u_hdr"), 0);
        glUniform1f(glGetUniformLocation(p, "u_exposure"), exposure);
        glBindVertexArray(r.empty_vao);
        glDrawArrays(GL_TRIANGLES, 0, 3);
        cu_gl_count_draw(1);
    }
    glBindVertexArray(0);
    glUseProgram(0);
    if (window) { /* raw copy of the stored sRGB bytes (GL_FRAMEBUFFER_SRGB off) */
        glBindFramebuffer(GL_READ_FRAMEBUFFER, t.ldr_fbo);
        glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
        glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL_COLOR_BUFFER_BIT, GL_NEAREST);
    }
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    GLenum e = glGetError();
    if (e != GL_NO_ERROR) {
        cu_error_set(err, CU_EXIT_IO, "GFX: GL error 0x%x while drawing the frame", (unsigned)e);
        return CU_EXIT_IO;
    }
    return 0;
}
