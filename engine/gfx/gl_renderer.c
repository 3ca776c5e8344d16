/* gl_renderer.c — the frame (renderer.h): sky, sunlit terrain with its cloud-shadow hook, the
 * cloud billboards of paper §6.2–6.3 (SPEC §5) composited back to front with premultiplied
 * "over", and the present pass. The same code draws in the GLFW window and in EGL headless.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/cmath.h"
#include "gfx/gl_internal.h"
#include "gfx/renderer.h"

#define TAG "GFX"

typedef struct renderer_state {
    bool live;
    cu_shader sky, terrain, cloud, present, sky_lut;
    GLuint lut_tex, lut_fbo;   /* the sky LUT (sky.glsl) */
    bool lut_ok;
    cu_sky_params lut_sky;     /* what the LUT holds */
    float lut_sun[3];
    GLuint empty_vao;          /* for full-screen triangles */
    GLuint sky_vao, sky_ebo;   /* the sky grid's triangles (vertices come from gl_VertexID) */
    GLuint quad_vao, quad_vbo, inst_vbo;
    size_t inst_cap;           /* instances the buffer holds */
    GLuint white, clear;       /* 1×1 fallback textures: all-lit shadow, transparent layer */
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
    int chunks_drawn;
    long tris_drawn;
    size_t order_cap;
} renderer_state;

static renderer_state r;

#define INST_FLOATS 12 /* + under_rotation (issue 6) */
#define LUT_W 256 /* sky LUT: 1.4° per texel in azimuth */
#define LUT_H 128
#define LUT_UNIT 3 /* centre 3, half w/h + yaw + tilt 4, weights 4 */
#define SKY_GX 64 /* sky grid cells: 20 px at 1280×720 */
#define SKY_GY 36

static GLuint tex1x1(const uint8_t rgba[4]) {
    GLuint t;
    glGenTextures(1, &t);
    glBindTexture(GL_TEXTURE_2D, t);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, 1, 1, 0, GL_RGBA, GL_UNSIGNED_BYTE, rgba);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glBindTexture(GL_TEXTURE_2D, 0);
    return t;
}

cu_status cu_renderer_setup(cu_error *err) {
    if (r.live) return 0;
    memset(&r, 0, sizeof r);
    const char *names[5] = {"sky", "terrain", "cloud", "present", "sky_lut"};
    cu_shader *slots[5] = {&r.sky, &r.terrain, &r.cloud, &r.present, &r.sky_lut};
    for (int i = 0; i < 5; i++) {
        *slots[i] = cu_gfx_shader_load(names[i], err);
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
    glBindBuffer(GL_ARRAY_BUFFER, r.inst_vbo);
    GLsizei stride = INST_FLOATS * sizeof(float);
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, stride, (void *)0);
    glVertexAttribDivisor(1, 1);
    glEnableVertexAttribArray(2);
    glVertexAttribPointer(2, 4, GL_FLOAT, GL_FALSE, stride, (void *)(3 * sizeof(float)));
    glVertexAttribDivisor(2, 1);
    glEnableVertexAttribArray(3);
    glVertexAttribPointer(3, 4, GL_FLOAT, GL_FALSE, stride, (void *)(7 * sizeof(float)));
    glVertexAttribDivisor(3, 1);
    glEnableVertexAttribArray(4);
    glVertexAttribPointer(4, 1, GL_FLOAT, GL_FALSE, stride, (void *)(11 * sizeof(float)));
    glVertexAttribDivisor(4, 1);
    glBindVertexArray(0);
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
    r.white = tex1x1((const uint8_t[4]){255, 255, 255, 255});
    r.clear = tex1x1((const uint8_t[4]){0, 0, 0, 0});
    r.live = true;
    return 0;
}

void cu_renderer_shutdown(void) {
    if (!r.live) return;
    cu_gfx_shader_destroy(r.sky);
    cu_gfx_shader_destroy(r.terrain);
    cu_gfx_shader_destroy(r.cloud);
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
    GLuint t[2] = {r.white, r.clear};
    glDeleteTextures(2, t);
    free(r.inst);
    free(r.order);
    free(r.md_count);
    free(r.md_first);
    free(r.chunk_lod);
    free(r.vis);
    memset(&r, 0, sizeof r);
}

/* ---------------------------------------------------------------- camera */

typedef struct view_basis { cu_v3 eye, right, up, fwd; double tan_half, aspect, near_p, far_p; } view_basis;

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

static bool grow(void **p, size_t *cap, size_t need, size_t elem);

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
static void draw_chunks(const cu_gl_mesh_info *m, const view_basis *b, const float *vp) {
    int nc = m->chunk_n, nch = nc * nc;
    size_t most = (size_t)nch * 5 + 1;
    if (!grow((void **)&r.md_count, &r.md_cap, most, sizeof *r.md_count) ||
        !grow((void **)&r.md_first, &r.md_cap2, most, sizeof *r.md_first) ||
        !grow((void **)&r.chunk_lod, &r.lod_cap, (size_t)nch, sizeof *r.chunk_lod) ||
        !grow((void **)&r.vis, &r.vis_cap, (size_t)nch, sizeof *r.vis))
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
    int k = 0;
    for (int v = 0; v < nvis; v++) {
        int i = r.vis[v].i, cx = i % nc, cz = i / nc, lod = r.chunk_lod[i];
        const cu_gl_chunk *c = &m->chunks[i];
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
    if (m->extra_count > 0) {
        r.md_count[k] = m->extra_count;
        r.md_first[k] = (const void *)((size_t)m->extra_first * sizeof(uint32_t));
        k++;
    }
    r.chunks_drawn = nvis + (m->extra_count > 0);
    r.tris_drawn = 0;
    for (int q = 0; q < k; q++) r.tris_drawn += r.md_count[q] / 3;
    if (k) glMultiDrawElements(GL_TRIANGLES, r.md_count, GL_UNSIGNED_INT, r.md_first, k);
}

static int cmp_far_first(const void *a, const void *b) {
    float da = ((const struct sort_item *)a)->d2, db = ((const struct sort_item *)b)->d2;
    if (da != db) return da > db ? -1 : 1;
    int ia = ((const struct sort_item *)a)->i, ib = ((const struct sort_item *)b)->i;
    return (ia > ib) - (ia < ib); /* stable: declaration order among equal distances */
}

static bool same_layers(const cu_cloud_quad *a, const cu_cloud_quad *b) {
    for (int k = 0; k < CU_CLOUD_LAYERS; k++)
        if (a->layers[k].id != b->layers[k].id) return false;
    return true;
}

static bool grow(void **p, size_t *cap, size_t need, size_t elem) {
    if (need <= *cap) return true;
    size_t nc = *cap ? *cap : 64;
    while (nc < need) nc *= 2;
    void *q = realloc(*p, nc * elem);
    if (!q) return false;
    *p = q;
    *cap = nc;
    return true;
}

static void draw_clouds(const cu_frame_desc *f, const view_basis *b, const float *vp, cu_v3 irr, float exposure) {
    int n = f->cloud_count;
    if (n <= 0 || !f->clouds) return;
    if (!grow((void **)&r.order, &r.order_cap, (size_t)n, sizeof *r.order) ||
        !grow((void **)&r.inst, &r.inst_host_cap, (size_t)n * INST_FLOATS, sizeof(float)))
        return;
    for (int i = 0; i < n; i++) {
        const cu_cloud_quad *q = &f->clouds[i];
        double dx = q->center[0] - b->eye.x, dy = q->center[1] - b->eye.y, dz = q->center[2] - b->eye.z;
        r.order[i] = (struct sort_item){(float)(dx * dx + dy * dy + dz * dz), i};
    }
    qsort(r.order, (size_t)n, sizeof *r.order, cmp_far_first);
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
    }
    glBindVertexArray(r.quad_vao);
    glBindBuffer(GL_ARRAY_BUFFER, r.inst_vbo);
    if ((size_t)n > r.inst_cap) {
        r.inst_cap = (size_t)n;
        glBufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(r.inst_cap * INST_FLOATS * sizeof(float)), NULL, GL_STREAM_DRAW);
    } else {
        glBufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(r.inst_cap * INST_FLOATS * sizeof(float)), NULL, GL_STREAM_DRAW);
    }
    glBufferSubData(GL_ARRAY_BUFFER, 0, (GLsizeiptr)((size_t)n * INST_FLOATS * sizeof(float)), r.inst);
    GLuint p = cu_gl_program(r.cloud);
    glUseProgram(p);
    glUniformMatrix4fv(glGetUniformLocation(p, "u_view_proj"), 1, GL_FALSE, vp);
    set3(p, "u_eye", b->eye.x, b->eye.y, b->eye.z);
    set3(p, "u_irradiance", irr.x, irr.y, irr.z);
    glUniform1f(glGetUniformLocation(p, "u_exposure"), exposure);
    static const char *samplers[CU_CLOUD_LAYERS] = {"u_layer0", "u_layer1", "u_layer2", "u_layer3"};
    for (int k = 0; k < CU_CLOUD_LAYERS; k++) glUniform1i(glGetUniformLocation(p, samplers[k]), k);
    glEnable(GL_BLEND);
    glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA); /* premultiplied "over" */
    glDepthMask(GL_FALSE);
    int start = 0;
    while (start < n) {
        const cu_cloud_quad *first = &f->clouds[r.order[start].i];
        int end = start + 1;
        while (end < n && same_layers(first, &f->clouds[r.order[end].i])) end++;
        for (int k = 0; k < CU_CLOUD_LAYERS; k++) {
            GLuint t = cu_gl_texture(first->layers[k]);
            glActiveTexture(GL_TEXTURE0 + (GLenum)k);
            glBindTexture(GL_TEXTURE_2D, t ? t : r.clear);
        }
        /* baseInstance needs GL 4.2, so offset the instance attributes instead */
        GLsizei stride = INST_FLOATS * sizeof(float);
        size_t off = (size_t)start * (size_t)stride;
        glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, stride, (void *)off);
        glVertexAttribPointer(2, 4, GL_FLOAT, GL_FALSE, stride, (void *)(off + 3 * sizeof(float)));
        glVertexAttribPointer(3, 4, GL_FLOAT, GL_FALSE, stride, (void *)(off + 7 * sizeof(float)));
        glVertexAttribPointer(4, 1, GL_FLOAT, GL_FALSE, stride, (void *)(off + 11 * sizeof(float)));
        glDrawArraysInstanced(GL_TRIANGLE_STRIP, 0, 4, end - start);
        cu_gl_count_draw(1);
        start = end;
    }
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);
    glActiveTexture(GL_TEXTURE0);
    glBindVertexArray(0);
}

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
        GLuint p = cu_gl_program(r.terrain);
        glUseProgram(p);
        glUniformMatrix4fv(glGetUniformLocation(p, "u_view_proj"), 1, GL_FALSE, vp);
        set3(p, "u_eye", b.eye.x, b.eye.y, b.eye.z);
        set3(p, "u_sun", sun.x, sun.y, sun.z);
        set3(p, "u_irradiance", irr.x, irr.y, irr.z);
        glUniform1f(glGetUniformLocation(p, "u_exposure"), shade_exposure);
        set_sky(p, &f->sky);
        bind_sky_lut(p);
        if (!m.has_colors) glVertexAttrib3f(2, 0.18f, 0.18f, 0.18f);
        glUniform1f(glGetUniformLocation(p, "u_height"), (float)(f->terrain_height > 0 ? f->terrain_height : 400.0));
        GLuint sh = cu_gl_texture(f->shadow);
        double ex = f->shadow_extent[0], ez = f->shadow_extent[1];
        if (!sh || !(ex > 0) || !(ez > 0)) { sh = r.white; ex = ez = 1; }
        glActiveTexture(GL_TEXTURE0);
        glBindTexture(GL_TEXTURE_2D, sh);
        glUniform1i(glGetUniformLocation(p, "u_shadow"), 0);
        glUniform2f(glGetUniformLocation(p, "u_shadow_origin"), (float)f->shadow_origin[0], (float)f->shadow_origin[1]);
        glUniform2f(glGetUniformLocation(p, "u_shadow_extent"), (float)ex, (float)ez);
        glBindVertexArray(m.vao);
        if (m.chunks)
            draw_chunks(&m, &b, vp);
        else {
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

    draw_clouds(f, &b, vp, irr, shade_exposure); /* 3. clouds */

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
