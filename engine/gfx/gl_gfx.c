/* gl_gfx.c — GPU resources behind typed handles (gfx.h): pools, the texture-upload budget,
 * shaders from assets/shaders with hot reload, render targets and screenshots.
 *
 * Pools are fixed arrays; a handle is (generation << 16) | (slot + 1), and a slot's generation is
 * bumped on destroy, so a stale handle never matches again (until 65535 reuses of that slot).
 * Textures are made in two steps: make copies the pixels into a queue entry (state PENDING), and
 * cu_gfx_frame_begin uploads queue entries in order within the per-frame byte budget (state VALID,
 * or FAILED if GL reported an error). This is how a streamed bake of many views stays smooth.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "gfx/gl_internal.h"

#define TAG "GFX"
#define MAX_MESHES 256
#define MAX_SHADERS 64
#define MAX_TARGETS 16

typedef struct tex_slot {
    uint16_t gen;
    bool used;
    cu_res_state state;
    GLuint gl;
    cu_texture_desc desc; /* data pointer cleared */
    size_t bytes;
    void *pending;        /* pixels waiting for upload (owned) */
    uint64_t pending_seq; /* FIFO order */
    int box[4], pending_box[4]; /* texels (x0, y0, x1, y1 inclusive) outside which every texel is
                                   zero, of the pixels shown / queued; x0 > x1: all zero */
    unsigned char *ones, *pending_ones; /* R32F: per CU_GL_ONES_TILE² tile, 1 = every texel is 1.0 */
    int enc;              /* 0, or a compact layer's CU_TEXENC_* format (its levels in pending) */
    int enc_levels;
    size_t enc_size[CU_TEXENC_MAX_LEVELS];
    float decode[4];      /* the layer's decode (texenc.h); (1, 1, 1, 0) for other textures */
    int pool, slice;      /* a compact layer's slice: pool index + 1 (0: none) and its slice there */
} tex_slot;

/* Layer pools (docs/sky_scale.md "Layer pools"): compact layers of one class (encoding, size of
 * level 0, level count) are slices of one GL_TEXTURE_2D_ARRAY, so quads whose layers share their
 * arrays draw in one instanced call. An array grows by a half (glCopyImageSubData into a larger
 * one) or, without copies, gets a sibling of its class; freed slices are reused; an array whose
 * last slice is freed is deleted. Other RGBA textures (RGBA16F layers, whose levels are
 * glGenerateMipmap's, which cannot be limited to one slice) are arrays of one slice of their own. */
#define MAX_POOLS 1024 /* arrays (cu_gfx_set_layer_pools(false): one per layer) */
#define POOL_FIRST 8 /* slices of a class's first array */
typedef struct layer_pool {
    bool used;
    int enc, width, height, levels; /* the class */
    GLuint gl;
    int cap, live;
    unsigned char *taken; /* per slice */
    size_t level_bytes[CU_TEXENC_MAX_LEVELS]; /* one slice's bytes per level */
    size_t slice_bytes;
} layer_pool;

typedef struct mesh_slot {
    uint16_t gen;
    bool used;
    GLuint vao, vbo[3], ebo;
    GLsizei index_count;
    bool has_colors;
    cu_gl_chunk *chunks; /* grid meshes: chunk_n² chunks (owned) */
    int chunk_n;
    float skirt_drop;
    GLsizei extra_first, extra_count;
} mesh_slot;

typedef struct shader_slot {
    uint16_t gen;
    bool used;
    char name[64];
    char defines[128]; /* macro names defined after the #version line (variants of one file pair) */
    GLuint program;
    uint32_t version;
    char *source_vs, *source_fs; /* last good sources, to detect changes on reload */
} shader_slot;

typedef struct target_slot {
    uint16_t gen;
    bool used;
    bool hdr_valid; /* the HDR colour holds the last frame drawn into this target */
    cu_gl_target_info t;
} target_slot;

typedef struct gfx_state {
    bool live;
    cu_gfx_desc desc;
    char assets[1024];
    char renderer[256];
    bool reversed_z;
    bool srgb_direct; /* texture views + immutable storage: 8-bit targets can be sRGB (direct frames) */
    tex_slot *tex;
    mesh_slot mesh[MAX_MESHES];
    shader_slot shader[MAX_SHADERS];
    target_slot target[MAX_TARGETS];
    uint64_t seq;
    cu_gfx_stats stats;
    int draws;
    layer_pool pools[MAX_POOLS];
    bool copy_image;   /* glCopyImageSubData (GL 4.3 or ARB_copy_image): pools grow in place */
    bool pools_off;    /* cu_gfx_set_layer_pools(false): every layer an array of its own */
} gfx_state;

static gfx_state g;

static bool is_array(const struct tex_slot *t);
static void pool_release(struct tex_slot *t);

/* ---------------------------------------------------------------- handles */

static uint32_t make_id(uint16_t gen, int slot) { return ((uint32_t)gen << 16) | (uint32_t)(slot + 1); }

/* Slot index of a live handle, or -1. */
static int slot_of(uint32_t id, int cap, const void *base, size_t stride) {
    if (!g.live || id == 0) return -1;
    int s = (int)(id & 0xffffu) - 1;
    if (s < 0 || s >= cap) return -1;
    const uint8_t *p = (const uint8_t *)base + (size_t)s * stride;
    /* every slot struct starts with { uint16_t gen; bool used; } */
    uint16_t gen;
    bool used;
    memcpy(&gen, p, sizeof gen);
    memcpy(&used, p + offsetof(tex_slot, used), sizeof used);
    if (!used || gen != (uint16_t)(id >> 16)) return -1;
    return s;
}

#define TEX_SLOT(id) slot_of((id), g.desc.max_textures, g.tex, sizeof(tex_slot))
#define MESH_SLOT(id) slot_of((id), MAX_MESHES, g.mesh, sizeof(mesh_slot))
#define SHADER_SLOT(id) slot_of((id), MAX_SHADERS, g.shader, sizeof(shader_slot))
#define TARGET_SLOT(id) slot_of((id), MAX_TARGETS, g.target, sizeof(target_slot))

static uint16_t next_gen(uint16_t gen) { return (uint16_t)(gen == 0xffffu ? 1 : gen + 1); }

/* ---------------------------------------------------------------- setup */

static void resolve_desc(cu_gfx_desc *d) {
    if (d->upload_budget == 0) d->upload_budget = 16u << 20;
    if (d->max_textures <= 0) d->max_textures = 4096;
    if (d->max_textures > 65535) d->max_textures = 65535;
}

cu_status cu_gfx_setup(const cu_gfx_desc *desc, cu_error *err) {
    if (g.live) {
        cu_error_set(err, CU_EXIT_IO, "GFX: already set up");
        return CU_EXIT_IO;
    }
    cu_gfx_desc d = desc ? *desc : (cu_gfx_desc){0};
    resolve_desc(&d);
    if (!epoxy_is_desktop_gl() || epoxy_gl_version() < 33) {
        cu_error_set(err, CU_EXIT_IO, "GFX: need a current desktop OpenGL 3.3 core context (have %s %d.%d)",
                     epoxy_is_desktop_gl() ? "GL" : "GLES or none", epoxy_gl_version() / 10, epoxy_gl_version() % 10);
        return CU_EXIT_IO;
    }
    memset(&g, 0, sizeof g);
    g.tex = calloc((size_t)d.max_textures, sizeof *g.tex);
    if (!g.tex) {
        cu_error_set(err, CU_EXIT_IO, "GFX: out of memory");
        return CU_EXIT_IO;
    }
    snprintf(g.assets, sizeof g.assets, "%s", cu_assets_dir(d.assets_dir));
    d.assets_dir = g.assets;
    g.desc = d;
    const char *r = (const char *)glGetString(GL_RENDERER);
    snprintf(g.renderer, sizeof g.renderer, "%s", r ? r : "unknown");
    g.reversed_z = epoxy_gl_version() >= 45 || epoxy_has_gl_extension("GL_ARB_clip_control");
    /* hdr_always forces the HDR + present path everywhere (for comparisons). */
    g.srgb_direct = (epoxy_gl_version() >= 43 || (epoxy_has_gl_extension("GL_ARB_texture_view") &&
                                                  epoxy_has_gl_extension("GL_ARB_texture_storage"))) &&
                    !d.hdr_always;
    g.copy_image = epoxy_gl_version() >= 43 || epoxy_has_gl_extension("GL_ARB_copy_image");
    g.live = true;
    CU_DEBUG(TAG, "OpenGL %d.%d on %s, %s depth, upload budget %zu bytes/frame, assets %s", epoxy_gl_version() / 10,
            epoxy_gl_version() % 10, g.renderer, g.reversed_z ? "reversed-Z" : "conventional", d.upload_budget, g.assets);
    return 0;
}

void cu_gfx_shutdown(void) {
    if (!g.live) return;
    for (int i = 0; i < g.desc.max_textures; i++)
        if (g.tex[i].used) cu_gfx_texture_destroy((cu_texture){make_id(g.tex[i].gen, i)});
    for (int i = 0; i < MAX_MESHES; i++)
        if (g.mesh[i].used) cu_gfx_mesh_destroy((cu_mesh){make_id(g.mesh[i].gen, i)});
    for (int i = 0; i < MAX_SHADERS; i++)
        if (g.shader[i].used) cu_gfx_shader_destroy((cu_shader){make_id(g.shader[i].gen, i)});
    for (int i = 0; i < MAX_TARGETS; i++)
        if (g.target[i].used) cu_gfx_target_destroy((cu_target){make_id(g.target[i].gen, i)});
    free(g.tex);
    memset(&g, 0, sizeof g);
}

cu_gfx_desc cu_gfx_query_desc(void) { return g.desc; }
const char *cu_gfx_query_renderer(void) { return g.live ? g.renderer : ""; }
bool cu_gfx_query_reversed_z(void) { return g.live && g.reversed_z; }
const char *cu_gfx_assets_dir(void) { return g.assets; }

void cu_gfx_finish(void) {
    if (g.live) glFinish();
}

void cu_gl_count_draw(int n) { g.draws += n; }
void cu_gl_frame_draws_reset(void) { g.draws = 0; }

int cu_gfx_target_height_max(void) {
    int h = 0;
    for (int i = 0; g.live && i < MAX_TARGETS; i++)
        if (g.target[i].used && g.target[i].t.height > h) h = g.target[i].t.height;
    return h;
}

cu_gfx_stats cu_gfx_query_stats(void) {
    cu_gfx_stats s = g.stats;
    s.pending_uploads = 0;
    s.pending_bytes = 0;
    s.live_textures = s.live_meshes = 0;
    if (g.live) {
        for (int i = 0; i < g.desc.max_textures; i++) {
            if (!g.tex[i].used) continue;
            s.live_textures++;
            if (g.tex[i].pending) {
                s.pending_uploads++;
                s.pending_bytes += g.tex[i].bytes;
            }
        }
        for (int i = 0; i < MAX_MESHES; i++) s.live_meshes += g.mesh[i].used;
    }
    s.draw_calls = g.draws;
    for (int i = 0; g.live && i < MAX_POOLS; i++) {
        const layer_pool *p = &g.pools[i];
        if (!p->used) continue;
        s.pool_arrays++;
        s.pool_slices += p->cap;
        s.pool_slices_used += p->live;
        s.pool_bytes += (size_t)p->cap * p->slice_bytes;
        s.pool_spare_bytes += (size_t)(p->cap - p->live) * p->slice_bytes;
    }
    return s;
}

bool cu_gfx_set_layer_pools(bool on) {
    bool was = !g.pools_off;
    g.pools_off = !on;
    return was;
}

/* ---------------------------------------------------------------- textures */

typedef struct fmt_info { GLint internal; GLenum format, type; size_t texel; } fmt_info;

static bool format_info(cu_pixel_format f, fmt_info *o) {
    switch (f) {
    case CU_PIXEL_DEFAULT:
    case CU_PIXEL_RGBA8: *o = (fmt_info){GL_RGBA8, GL_RGBA, GL_UNSIGNED_BYTE, 4}; return true;
    case CU_PIXEL_SRGB8A8: *o = (fmt_info){GL_SRGB8_ALPHA8, GL_RGBA, GL_UNSIGNED_BYTE, 4}; return true;
    case CU_PIXEL_RGBA16F: *o = (fmt_info){GL_RGBA16F, GL_RGBA, GL_FLOAT, 16}; return true;
    case CU_PIXEL_RGBA32F: *o = (fmt_info){GL_RGBA32F, GL_RGBA, GL_FLOAT, 16}; return true;
    case CU_PIXEL_R32F: *o = (fmt_info){GL_R32F, GL_RED, GL_FLOAT, 4}; return true;
    case CU_PIXEL_R8: *o = (fmt_info){GL_R8, GL_RED, GL_UNSIGNED_BYTE, 1}; return true;
    }
    return false;
}

/* The smallest texel box outside which every texel of `data` is all-zero bits (any channel
 * non-zero, even −0.0, counts as content). Formats with other than 4 channels: the whole image. */
static void content_box(const tex_slot *t, const void *data, int box[4]) {
    int w = t->desc.width, h = t->desc.height;
    box[0] = 0; box[1] = 0; box[2] = w - 1; box[3] = h - 1;
    fmt_info fi;
    if (!format_info(t->desc.format, &fi) || fi.format != GL_RGBA) return;
    box[0] = w; box[1] = h; box[2] = -1; box[3] = -1;
    if (!data) return;
    const unsigned char *px = data;
    for (int y = 0; y < h; y++) {
        const unsigned char *row = px + (size_t)y * (size_t)w * fi.texel;
        int first = -1, last = -1;
        for (int x = 0; x < w; x++) {
            const unsigned char *tx = row + (size_t)x * fi.texel;
            bool any = false;
            for (size_t b = 0; b < fi.texel && !any; b++) any = tx[b] != 0;
            if (any) { if (first < 0) first = x; last = x; }
        }
        if (first < 0) continue;
        if (first < box[0]) box[0] = first;
        if (last > box[2]) box[2] = last;
        if (y < box[1]) box[1] = y;
        box[3] = y;
    }
}

/* R32F textures (cloud-shadow maps): which CU_GL_ONES_TILE² tiles hold only 1.0 (NULL for other
 * formats, or without memory: then no tile counts as all ones). */
static unsigned char *ones_tiles(const tex_slot *t, const float *data) {
    if (t->desc.format != CU_PIXEL_R32F || !data) return NULL;
    int w = t->desc.width, h = t->desc.height, tw = (w + CU_GL_ONES_TILE - 1) / CU_GL_ONES_TILE;
    int th = (h + CU_GL_ONES_TILE - 1) / CU_GL_ONES_TILE;
    unsigned char *m = malloc((size_t)tw * (size_t)th);
    if (!m) return NULL;
    memset(m, 1, (size_t)tw * (size_t)th);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            if (data[(size_t)y * (size_t)w + (size_t)x] != 1.0f)
                m[(size_t)(y / CU_GL_ONES_TILE) * (size_t)tw + (size_t)(x / CU_GL_ONES_TILE)] = 0;
    return m;
}

static bool queue_pixels(tex_slot *t, const void *data) {
    void *copy = calloc(1, t->bytes);
    if (!copy) return false;
    if (data) memcpy(copy, data, t->bytes);
    content_box(t, copy, t->pending_box);
    free(t->pending_ones);
    t->pending_ones = ones_tiles(t, copy);
    free(t->pending);
    t->pending = copy;
    t->pending_seq = ++g.seq;
    return true;
}

cu_texture cu_gfx_texture_make(const cu_texture_desc *desc) {
    cu_texture none = {0};
    fmt_info fi;
    if (!g.live || !desc || desc->width <= 0 || desc->height <= 0 || desc->width > 16384 || desc->height > 16384 ||
        !format_info(desc->format, &fi)) {
        CU_WARN(TAG, "texture_make: bad desc");
        return none;
    }
    int s = -1;
    for (int i = 0; i < g.desc.max_textures; i++)
        if (!g.tex[i].used) { s = i; break; }
    if (s < 0) {
        CU_WARN(TAG, "texture_make: pool full (%d textures)", g.desc.max_textures);
        return none;
    }
    tex_slot *t = &g.tex[s];
    uint16_t gen = next_gen(t->gen);
    memset(t, 0, sizeof *t);
    t->gen = gen;
    t->desc = *desc;
    t->desc.data = NULL;
    t->bytes = (size_t)desc->width * (size_t)desc->height * fi.texel;
    if (!queue_pixels(t, desc->data)) {
        CU_WARN(TAG, "texture_make: out of memory for %zu bytes", t->bytes);
        return none;
    }
    t->used = true;
    t->state = CU_RES_PENDING;
    t->decode[0] = t->decode[1] = t->decode[2] = 1.0f;
    return (cu_texture){make_id(gen, s)};
}

cu_texture cu_gfx_texture_make_encoded(const cu_texenc *e, int first) {
    if (!e || !e->data || first < 0 || first >= e->levels) return (cu_texture){0};
    int w = (e->width >> first) > 0 ? e->width >> first : 1, h = (e->height >> first) > 0 ? e->height >> first : 1;
    /* a zero-sized RGBA8 slot of the right size, then the encoded levels as its pending pixels */
    cu_texture tx = cu_gfx_texture_make(&(cu_texture_desc){.width = 1, .height = 1, .mipmaps = true});
    int s = TEX_SLOT(tx.id);
    if (s < 0) return (cu_texture){0};
    tex_slot *t = &g.tex[s];
    size_t bytes = 0;
    for (int l = first; l < e->levels; l++) bytes += e->size[l];
    void *copy = malloc(bytes);
    if (!copy) {
        cu_gfx_texture_destroy(tx);
        return (cu_texture){0};
    }
    memcpy(copy, e->data + e->offset[first], bytes);
    free(t->pending);
    t->pending = copy;
    t->desc.width = w;
    t->desc.height = h;
    t->bytes = bytes;
    t->enc = e->format;
    t->enc_levels = e->levels - first;
    for (int l = first; l < e->levels; l++) t->enc_size[l - first] = e->size[l];
    memcpy(t->decode, e->decode, sizeof t->decode);
    /* the content box at this level: texels that cover any non-zero level-0 texel */
    if (e->box[0] > e->box[2]) {
        t->pending_box[0] = w; t->pending_box[1] = h; t->pending_box[2] = -1; t->pending_box[3] = -1;
    } else {
        t->pending_box[0] = e->box[0] >> first; t->pending_box[1] = e->box[1] >> first;
        t->pending_box[2] = e->box[2] >> first; t->pending_box[3] = e->box[3] >> first;
    }
    return tx;
}

cu_texture cu_gfx_texture_make_layer(const cu_image *img) {
    if (!img || !img->rgba) return (cu_texture){0};
    return cu_gfx_texture_make(&(cu_texture_desc){.width = img->width, .height = img->height,
                                                  .format = CU_PIXEL_RGBA16F, .mipmaps = true, .data = img->rgba});
}

bool cu_gfx_texture_update(cu_texture h, const void *data) {
    int s = TEX_SLOT(h.id);
    if (s < 0 || !data || g.tex[s].enc) return false;
    return queue_pixels(&g.tex[s], data);
}

void cu_gfx_texture_destroy(cu_texture h) {
    int s = TEX_SLOT(h.id);
    if (s < 0) return;
    tex_slot *t = &g.tex[s];
    if (t->pool) pool_release(t);
    else if (t->gl) glDeleteTextures(1, &t->gl);
    free(t->pending);
    free(t->ones);
    free(t->pending_ones);
    uint16_t gen = t->gen;
    memset(t, 0, sizeof *t);
    t->gen = next_gen(gen); /* the old handle can never match again */
}

cu_res_state cu_gfx_texture_state(cu_texture h) {
    int s = TEX_SLOT(h.id);
    return s < 0 ? CU_RES_INVALID : g.tex[s].state;
}

size_t cu_gfx_texture_bytes(cu_texture h) {
    int s = TEX_SLOT(h.id);
    return s < 0 ? 0 : g.tex[s].bytes;
}

GLuint cu_gl_texture(cu_texture h) {
    int s = TEX_SLOT(h.id);
    if (s < 0 || g.tex[s].state != CU_RES_VALID) return 0;
    return g.tex[s].pool ? g.pools[g.tex[s].pool - 1].gl : g.tex[s].gl;
}

GLuint cu_gl_texture_info(cu_texture h, cu_gl_texture_info_t *out) {
    int s = TEX_SLOT(h.id);
    if (s < 0 || g.tex[s].state != CU_RES_VALID) return 0;
    const tex_slot *t = &g.tex[s];
    out->width = t->desc.width;
    out->height = t->desc.height;
    out->mipmaps = t->desc.mipmaps;
    memcpy(out->box, t->box, sizeof out->box);
    out->ones = t->ones;
    memcpy(out->decode, t->decode, sizeof out->decode);
    out->array = t->pool || is_array(t);
    out->slice = t->slice;
    return t->pool ? g.pools[t->pool - 1].gl : t->gl;
}

/* RGBA textures are 2D arrays (the cloud pass samples every layer as one): of one slice unless pooled */
static bool is_array(const tex_slot *t) {
    fmt_info fi;
    return t->enc || (format_info(t->desc.format, &fi) && fi.format == GL_RGBA);
}

static GLenum enc_internal(int enc) {
    return enc == CU_TEXENC_LA_RGTC ? GL_COMPRESSED_RG_RGTC2 : GL_COMPRESSED_RGBA_S3TC_DXT5_EXT;
}

static void pool_params(GLint levels) {
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MAX_LEVEL, levels - 1);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
}

/* A new array of `cap` slices of the class (zeroed levels); 0 without memory. */
static GLuint pool_alloc(const layer_pool *p, int cap) {
    size_t most = 0;
    for (int l = 0; l < p->levels; l++) most = p->level_bytes[l] > most ? p->level_bytes[l] : most;
    unsigned char *zero = calloc((size_t)cap, most);
    if (!zero) return 0;
    GLuint a;
    glGenTextures(1, &a);
    glBindTexture(GL_TEXTURE_2D_ARRAY, a);
    for (int l = 0; l < p->levels; l++) {
        int w = (p->width >> l) > 0 ? p->width >> l : 1, h = (p->height >> l) > 0 ? p->height >> l : 1;
        glCompressedTexImage3D(GL_TEXTURE_2D_ARRAY, l, enc_internal(p->enc), w, h, cap, 0,
                               (GLsizei)(p->level_bytes[l] * (size_t)cap), zero);
    }
    pool_params(p->levels);
    free(zero);
    return a;
}

/* Grow array p by a half (at least POOL_FIRST slices), copying its slices; false when it cannot. */
static bool pool_grow(layer_pool *p) {
    int cap = p->cap + (p->cap / 2 > POOL_FIRST ? p->cap / 2 : POOL_FIRST);
    unsigned char *taken = realloc(p->taken, (size_t)cap);
    if (!taken) return false;
    p->taken = taken;
    GLuint a = pool_alloc(p, cap);
    if (!a) return false;
    for (int l = 0; l < p->levels; l++) {
        int w = (p->width >> l) > 0 ? p->width >> l : 1, h = (p->height >> l) > 0 ? p->height >> l : 1;
        glCopyImageSubData(p->gl, GL_TEXTURE_2D_ARRAY, l, 0, 0, 0, a, GL_TEXTURE_2D_ARRAY, l, 0, 0, 0, w, h, p->cap);
    }
    glDeleteTextures(1, &p->gl);
    memset(p->taken + p->cap, 0, (size_t)(cap - p->cap));
    p->gl = a;
    p->cap = cap;
    return true;
}

/* A free slice for texture t's class: in an array of the class with room, else in one grown, else
 * in a new array (the class's first, or a sibling). Sets t->pool, t->slice; false when none. */
static bool pool_take(tex_slot *t) {
    int w = t->desc.width, h = t->desc.height, spare = -1, same = -1, total = 0;
    for (int i = 0; i < MAX_POOLS; i++) {
        layer_pool *p = &g.pools[i];
        if (!p->used) { if (spare < 0) spare = i; continue; }
        if (p->enc != t->enc || p->width != w || p->height != h || p->levels != t->enc_levels) continue;
        total += p->cap;
        if (p->live < p->cap) { same = i; break; }
        if (same < 0) same = i;
    }
    int at = -1;
    if (same >= 0 && g.pools[same].live < g.pools[same].cap) at = same;
    else if (same >= 0 && g.copy_image && !g.pools_off && pool_grow(&g.pools[same])) at = same;
    else if (spare >= 0) {
        layer_pool *p = &g.pools[spare];
        memset(p, 0, sizeof *p);
        p->enc = t->enc; p->width = w; p->height = h; p->levels = t->enc_levels;
        for (int l = 0; l < p->levels; l++) { p->level_bytes[l] = t->enc_size[l]; p->slice_bytes += t->enc_size[l]; }
        p->cap = g.pools_off ? 1 : total / 2 > POOL_FIRST ? total / 2 : POOL_FIRST;
        p->taken = calloc((size_t)p->cap, 1);
        p->gl = p->taken ? pool_alloc(p, p->cap) : 0;
        if (!p->gl) { free(p->taken); p->taken = NULL; return false; }
        p->used = true;
        at = spare;
    }
    if (at < 0) return false;
    layer_pool *p = &g.pools[at];
    int k = 0;
    while (p->taken[k]) k++;
    p->taken[k] = 1;
    p->live++;
    t->pool = at + 1;
    t->slice = k;
    return true;
}

static void pool_release(tex_slot *t) {
    layer_pool *p = &g.pools[t->pool - 1];
    p->taken[t->slice] = 0;
    if (--p->live == 0) {
        glDeleteTextures(1, &p->gl);
        free(p->taken);
        memset(p, 0, sizeof *p);
    }
    t->pool = 0;
    t->slice = 0;
}

/* A compact layer: every level as it was encoded (no glGenerateMipmap), into its slice. */
static void upload_encoded(tex_slot *t) {
    if (!t->pool && !pool_take(t)) {
        glGetError();
        return; /* reported as a failed upload below */
    }
    const layer_pool *p = &g.pools[t->pool - 1];
    glBindTexture(GL_TEXTURE_2D_ARRAY, p->gl);
    const unsigned char *px = t->pending;
    for (int l = 0; l < t->enc_levels; l++) {
        int w = (t->desc.width >> l) > 0 ? t->desc.width >> l : 1, h = (t->desc.height >> l) > 0 ? t->desc.height >> l : 1;
        glCompressedTexSubImage3D(GL_TEXTURE_2D_ARRAY, l, 0, 0, t->slice, w, h, 1, enc_internal(t->enc),
                                  (GLsizei)t->enc_size[l], px);
        px += t->enc_size[l];
    }
    glBindTexture(GL_TEXTURE_2D_ARRAY, 0);
}

static void upload(tex_slot *t) {
    fmt_info fi;
    format_info(t->desc.format, &fi);
    while (glGetError() != GL_NO_ERROR) {}
    if (t->enc) {
        upload_encoded(t);
    } else { /* an array of one slice, or a 2D texture */
        bool fresh = t->gl == 0, array = is_array(t);
        GLenum target = array ? GL_TEXTURE_2D_ARRAY : GL_TEXTURE_2D;
        int w = t->desc.width, h = t->desc.height;
        if (fresh) glGenTextures(1, &t->gl);
        glBindTexture(target, t->gl);
        glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
        if (fresh && array) glTexImage3D(target, 0, fi.internal, w, h, 1, 0, fi.format, fi.type, t->pending);
        else if (fresh) glTexImage2D(target, 0, fi.internal, w, h, 0, fi.format, fi.type, t->pending);
        else if (array) glTexSubImage3D(target, 0, 0, 0, 0, w, h, 1, fi.format, fi.type, t->pending);
        else glTexSubImage2D(target, 0, 0, 0, w, h, fi.format, fi.type, t->pending);
        if (fresh) {
            GLint wrap = t->desc.repeat ? GL_REPEAT : GL_CLAMP_TO_EDGE;
            glTexParameteri(target, GL_TEXTURE_WRAP_S, wrap);
            glTexParameteri(target, GL_TEXTURE_WRAP_T, wrap);
            GLint mag = t->desc.nearest ? GL_NEAREST : GL_LINEAR;
            GLint min = t->desc.mipmaps ? (t->desc.nearest ? GL_NEAREST_MIPMAP_NEAREST : GL_LINEAR_MIPMAP_LINEAR) : mag;
            glTexParameteri(target, GL_TEXTURE_MAG_FILTER, mag);
            glTexParameteri(target, GL_TEXTURE_MIN_FILTER, min);
        }
        if (t->desc.mipmaps) glGenerateMipmap(target);
        if (array) glBindTexture(GL_TEXTURE_2D_ARRAY, 0);
    }
    glBindTexture(GL_TEXTURE_2D, 0);
    GLenum e = glGetError();
    free(t->pending);
    t->pending = NULL;
    memcpy(t->box, t->pending_box, sizeof t->box);
    free(t->ones);
    t->ones = t->pending_ones;
    t->pending_ones = NULL;
    if (e != GL_NO_ERROR || (t->enc && !t->pool)) {
        CU_WARN(TAG, "texture upload %dx%d failed: GL error 0x%x%s", t->desc.width, t->desc.height, (unsigned)e,
                t->enc && !t->pool ? " (no layer pool slice)" : "");
        t->state = CU_RES_FAILED;
    } else {
        t->state = CU_RES_VALID;
    }
}

bool cu_gfx_texture_flush(cu_texture h) {
    int s = TEX_SLOT(h.id);
    if (s < 0 || !g.live) return false;
    tex_slot *t = &g.tex[s];
    if (t->pending) {
        upload(t);
        g.stats.frame_upload_bytes += t->bytes;
        g.stats.frame_uploads++;
    }
    return t->state == CU_RES_VALID;
}

void cu_gfx_frame_begin(void) {
    if (!g.live) return;
    g.stats.frame++;
    g.stats.frame_upload_bytes = 0;
    g.stats.frame_uploads = 0;
    for (;;) {
        /* the oldest queued upload */
        int best = -1;
        for (int i = 0; i < g.desc.max_textures; i++)
            if (g.tex[i].used && g.tex[i].pending && (best < 0 || g.tex[i].pending_seq < g.tex[best].pending_seq))
                best = i;
        if (best < 0) break;
        tex_slot *t = &g.tex[best];
        bool fits = g.stats.frame_upload_bytes + t->bytes <= g.desc.upload_budget;
        if (!fits && g.stats.frame_uploads > 0) break; /* strict FIFO: wait for the next frame */
        upload(t);
        g.stats.frame_upload_bytes += t->bytes;
        g.stats.frame_uploads++;
    }
}

/* ---------------------------------------------------------------- meshes */

/* Chunked level of detail for grid meshes (cu_mesh_desc.grid_n): the grid is cut into chunks of
 * CU_GL_CHUNK cells; each chunk has index ranges for strides 1, 2, 4, 8, 16 plus a skirt hanging
 * below its border (to lowered copies of the grid vertices), which hides the cracks where chunks
 * of different strides meet. A software rasteriser's vertex stage is what limits it, so the
 * renderer culls chunks against the frustum and picks coarser strides far away. */
static void push_tri(uint32_t **p, uint32_t a, uint32_t b, uint32_t c) {
    (*p)[0] = a; (*p)[1] = b; (*p)[2] = c;
    *p += 3;
}

static bool build_chunks(mesh_slot *m, const cu_mesh_desc *d, uint32_t **idx_out, size_t *nidx_out) {
    int n = d->grid_n, cells = n - 1, nc = cells / CU_GL_CHUNK;
    uint32_t lowered = (uint32_t)d->vertex_count; /* lowered copy of grid vertex i is lowered + i */
    size_t cap = (size_t)d->index_count;
    for (int l = 0; l < CU_GL_LODS; l++) {
        int q = CU_GL_CHUNK >> l;
        cap += (size_t)nc * (size_t)nc * ((size_t)q * (size_t)q * 6 + 4 * (size_t)q * 6);
    }
    uint32_t *idx = malloc(cap * sizeof(uint32_t)), *p = idx;
    m->chunks = calloc((size_t)nc * (size_t)nc, sizeof *m->chunks);
    if (!idx || !m->chunks) { free(idx); free(m->chunks); m->chunks = NULL; return false; }
    m->chunk_n = nc;
    for (int cz = 0; cz < nc; cz++)
        for (int cx = 0; cx < nc; cx++) {
            cu_gl_chunk *c = &m->chunks[cz * nc + cx];
            int x0 = cx * CU_GL_CHUNK, z0 = cz * CU_GL_CHUNK;
            for (int k = 0; k < 3; k++) { c->lo[k] = 1e30f; c->hi[k] = -1e30f; }
            for (int z = z0; z <= z0 + CU_GL_CHUNK; z++)
                for (int x = x0; x <= x0 + CU_GL_CHUNK; x++) {
                    const float *v = d->positions + 3 * (size_t)(x + n * z);
                    for (int k = 0; k < 3; k++) {
                        if (v[k] < c->lo[k]) c->lo[k] = v[k];
                        if (v[k] > c->hi[k]) c->hi[k] = v[k];
                    }
                }
            c->lo[1] -= m->skirt_drop;
            for (int l = 0; l < CU_GL_LODS; l++) {
                int st = 1 << l;
                c->first[l] = (GLsizei)(p - idx);
#define V(x, z) ((uint32_t)((x) + n * (z)))
                for (int z = z0; z < z0 + CU_GL_CHUNK; z += st)
                    for (int x = x0; x < x0 + CU_GL_CHUNK; x += st) {
                        push_tri(&p, V(x, z), V(x, z + st), V(x + st, z));
                        push_tri(&p, V(x + st, z), V(x, z + st), V(x + st, z + st));
                    }
                c->count[l] = (GLsizei)(p - idx) - c->first[l];
                for (int k = 0; k < 4; k++) { /* skirts: four edges, each its own range */
                    c->skirt_first[l][k] = (GLsizei)(p - idx);
                    for (int e = 0; e < CU_GL_CHUNK; e += st) {
                        uint32_t a[4][2] = {{V(x0 + e, z0), V(x0 + e + st, z0)},
                                            {V(x0 + e, z0 + CU_GL_CHUNK), V(x0 + e + st, z0 + CU_GL_CHUNK)},
                                            {V(x0, z0 + e), V(x0, z0 + e + st)},
                                            {V(x0 + CU_GL_CHUNK, z0 + e), V(x0 + CU_GL_CHUNK, z0 + e + st)}};
                        push_tri(&p, a[k][0], a[k][1], lowered + a[k][0]);
                        push_tri(&p, a[k][1], lowered + a[k][1], lowered + a[k][0]);
                    }
                    c->skirt_count[l][k] = (GLsizei)(p - idx) - c->skirt_first[l][k];
                }
#undef V
            }
        }
    /* the triangles after the grid's (grid_index_count) are drawn as given, always */
    m->extra_first = (GLsizei)(p - idx);
    for (int i = d->grid_index_count; i < d->index_count; i++) *p++ = d->indices[i];
    m->extra_count = (GLsizei)(p - idx) - m->extra_first;
    *idx_out = idx;
    *nidx_out = (size_t)(p - idx);
    return true;
}

cu_mesh cu_gfx_mesh_make(const cu_mesh_desc *d) {
    cu_mesh none = {0};
    if (!g.live || !d || !d->positions || !d->normals || !d->indices || d->vertex_count <= 0 || d->index_count <= 0 ||
        d->index_count % 3) {
        CU_WARN(TAG, "mesh_make: bad desc");
        return none;
    }
    for (int i = 0; i < d->index_count; i++)
        if (d->indices[i] >= (uint32_t)d->vertex_count) {
            CU_WARN(TAG, "mesh_make: index %d out of range (%u >= %d)", i, d->indices[i], d->vertex_count);
            return none;
        }
    bool grid = d->grid_n >= CU_GL_CHUNK + 1 && (d->grid_n - 1) % CU_GL_CHUNK == 0 &&
                d->grid_n * d->grid_n <= d->vertex_count && d->grid_index_count >= 0 &&
                d->grid_index_count <= d->index_count && d->grid_index_count % 3 == 0;
    if (d->grid_n && !grid) CU_WARN(TAG, "mesh_make: grid_n %d unusable for chunks of %d: drawn whole", d->grid_n, CU_GL_CHUNK);
    int s = -1;
    for (int i = 0; i < MAX_MESHES; i++)
        if (!g.mesh[i].used) { s = i; break; }
    if (s < 0) {
        CU_WARN(TAG, "mesh_make: pool full");
        return none;
    }
    mesh_slot *m = &g.mesh[s];
    uint16_t gen = next_gen(m->gen);
    memset(m, 0, sizeof *m);
    m->gen = gen;
    /* vertex arrays: in grid mode, followed by the lowered copies of the grid vertices */
    int nv = d->vertex_count, ng = grid ? d->grid_n * d->grid_n : 0;
    float *pos = NULL, *nrm = NULL, *col = NULL;
    const float *P = d->positions, *N = d->normals, *C = d->colors;
    uint32_t *idx = NULL;
    size_t nidx = (size_t)d->index_count;
    if (grid) {
        float x0 = d->positions[0], x1 = d->positions[3];
        m->skirt_drop = 2.0f * fabsf(x1 - x0) + 1.0f;
        size_t tot = (size_t)(nv + ng) * 3;
        pos = malloc(tot * sizeof(float));
        nrm = malloc(tot * sizeof(float));
        col = d->colors ? malloc(tot * sizeof(float)) : NULL;
        if (!pos || !nrm || (d->colors && !col) || !build_chunks(m, d, &idx, &nidx)) {
            free(pos); free(nrm); free(col); free(idx);
            CU_WARN(TAG, "mesh_make: out of memory");
            return none;
        }
        memcpy(pos, d->positions, (size_t)nv * 3 * sizeof(float));
        memcpy(pos + (size_t)nv * 3, d->positions, (size_t)ng * 3 * sizeof(float));
        for (int i = 0; i < ng; i++) pos[(size_t)(nv + i) * 3 + 1] -= m->skirt_drop;
        memcpy(nrm, d->normals, (size_t)nv * 3 * sizeof(float));
        memcpy(nrm + (size_t)nv * 3, d->normals, (size_t)ng * 3 * sizeof(float));
        if (col) {
            memcpy(col, d->colors, (size_t)nv * 3 * sizeof(float));
            memcpy(col + (size_t)nv * 3, d->colors, (size_t)ng * 3 * sizeof(float));
        }
        P = pos; N = nrm; C = col;
        nv += ng;
    }
    m->used = true;
    glGenVertexArrays(1, &m->vao);
    glBindVertexArray(m->vao);
    glGenBuffers(3, m->vbo);
    glGenBuffers(1, &m->ebo);
    GLsizeiptr vbytes = (GLsizeiptr)nv * 3 * (GLsizeiptr)sizeof(float);
    glBindBuffer(GL_ARRAY_BUFFER, m->vbo[0]);
    glBufferData(GL_ARRAY_BUFFER, vbytes, P, GL_STATIC_DRAW);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 0, NULL);
    glBindBuffer(GL_ARRAY_BUFFER, m->vbo[1]);
    glBufferData(GL_ARRAY_BUFFER, vbytes, N, GL_STATIC_DRAW);
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, 0, NULL);
    if (C) {
        glBindBuffer(GL_ARRAY_BUFFER, m->vbo[2]);
        glBufferData(GL_ARRAY_BUFFER, vbytes, C, GL_STATIC_DRAW);
        glEnableVertexAttribArray(2);
        glVertexAttribPointer(2, 3, GL_FLOAT, GL_FALSE, 0, NULL);
    } else {
        glDisableVertexAttribArray(2); /* the renderer sets the constant attribute at draw time */
    }
    m->has_colors = C != NULL;
    glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, m->ebo);
    glBufferData(GL_ELEMENT_ARRAY_BUFFER, (GLsizeiptr)nidx * (GLsizeiptr)sizeof(uint32_t), idx ? idx : d->indices,
                 GL_STATIC_DRAW);
    glBindVertexArray(0);
    m->index_count = (GLsizei)nidx;
    free(pos); free(nrm); free(col); free(idx);
    return (cu_mesh){make_id(gen, s)};
}

void cu_gfx_mesh_destroy(cu_mesh h) {
    int s = MESH_SLOT(h.id);
    if (s < 0) return;
    mesh_slot *m = &g.mesh[s];
    glDeleteVertexArrays(1, &m->vao);
    glDeleteBuffers(3, m->vbo);
    glDeleteBuffers(1, &m->ebo);
    free(m->chunks);
    uint16_t gen = m->gen;
    memset(m, 0, sizeof *m);
    m->gen = next_gen(gen);
}

cu_res_state cu_gfx_mesh_state(cu_mesh h) { return MESH_SLOT(h.id) < 0 ? CU_RES_INVALID : CU_RES_VALID; }

bool cu_gl_mesh(cu_mesh h, cu_gl_mesh_info *out) {
    int s = MESH_SLOT(h.id);
    if (s < 0) return false;
    out->vao = g.mesh[s].vao;
    out->index_count = g.mesh[s].index_count;
    out->has_colors = g.mesh[s].has_colors;
    out->chunks = g.mesh[s].chunks;
    out->chunk_n = g.mesh[s].chunk_n;
    out->extra_first = g.mesh[s].extra_first;
    out->extra_count = g.mesh[s].extra_count;
    return true;
}

/* ---------------------------------------------------------------- shaders */

enum { SHADER_NAME_MAX = 256 }; /* an #include name, with its NUL; longer names are cut */

/* Read ASSETS/shaders/file with `#include "x"` lines expanded (one level deep is all we use;
 * deeper nesting works up to 4 levels). Returns malloc'd text or NULL + err. */
static char *read_shader(const char *file, int depth, cu_error *err) {
    char path[sizeof g.assets + sizeof "/shaders/" + SHADER_NAME_MAX]; /* cannot truncate */
    snprintf(path, sizeof path, "%s/shaders/%s", g.assets, file);
    size_t n;
    char *src = cu_read_file(path, &n, 1u << 20, err);
    if (!src) return NULL;
    size_t cap = n + 1, len = 0;
    char *out = malloc(cap);
    if (!out) { free(src); cu_error_set(err, CU_EXIT_IO, "out of memory"); return NULL; }
    int line = 1;
    for (char *p = src; *p;) {
        char *eol = strchr(p, '\n');
        size_t ll = eol ? (size_t)(eol - p + 1) : strlen(p);
        const char *chunk = p;
        size_t clen = ll;
        char *inc = NULL;
        if (!strncmp(p, "#include \"", 10)) {
            char *q = strchr(p + 10, '"');
            if (!q || q > p + ll || depth >= 4) {
                cu_error_set(err, CU_EXIT_INPUT, "%s:%d:1: bad #include", path, line);
                free(src); free(out);
                return NULL;
            }
            char name[SHADER_NAME_MAX];
            snprintf(name, sizeof name, "%.*s", (int)(q - (p + 10)), p + 10);
            inc = read_shader(name, depth + 1, err);
            if (!inc) { free(src); free(out); return NULL; }
            chunk = inc;
            clen = strlen(inc);
        }
        if (len + clen + 2 > cap) {
            cap = (len + clen + 2) * 2;
            char *o2 = realloc(out, cap);
            if (!o2) { free(inc); free(src); free(out); cu_error_set(err, CU_EXIT_IO, "out of memory"); return NULL; }
            out = o2;
        }
        memcpy(out + len, chunk, clen);
        len += clen;
        if (inc) { out[len++] = '\n'; free(inc); }
        p += ll;
        line++;
    }
    out[len] = 0;
    free(src);
    return out;
}

/* NAME.EXT with `#define D 1` for every name in `defines` (space-separated) inserted after the
 * first line (the #version line). */
static char *read_stage(const char *name, const char *ext, const char *defines, cu_error *err) {
    char f[128];
    snprintf(f, sizeof f, "%s.%s", name, ext);
    char *src = read_shader(f, 0, err);
    if (!src || !defines || !defines[0]) return src;
    char *nl = strchr(src, '\n');
    size_t head = nl ? (size_t)(nl - src + 1) : strlen(src);
    size_t extra = 0;
    for (const char *d = defines; *d;) {
        while (*d == ' ') d++;
        size_t l = strcspn(d, " ");
        if (l) extra += l + 12;
        d += l;
    }
    char *out = malloc(strlen(src) + extra + 2);
    if (!out) { free(src); cu_error_set(err, CU_EXIT_IO, "out of memory"); return NULL; }
    memcpy(out, src, head);
    size_t len = head;
    if (!nl) out[len++] = '\n';
    for (const char *d = defines; *d;) {
        while (*d == ' ') d++;
        size_t l = strcspn(d, " ");
        if (l) len += (size_t)sprintf(out + len, "#define %.*s 1\n", (int)l, d);
        d += l;
    }
    strcpy(out + len, src + head);
    free(src);
    return out;
}

static GLuint compile(GLenum type, const char *src, const char *what, cu_error *err) {
    GLuint sh = glCreateShader(type);
    glShaderSource(sh, 1, &src, NULL);
    glCompileShader(sh);
    GLint ok = 0;
    glGetShaderiv(sh, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        char log[400];
        glGetShaderInfoLog(sh, sizeof log, NULL, log);
        cu_error_set(err, CU_EXIT_IO, "shader %s: %s", what, log);
        glDeleteShader(sh);
        return 0;
    }
    return sh;
}

static GLuint build_program(const char *name, const char *defines, char **vs_out, char **fs_out, cu_error *err) {
    char *vs = read_stage(name, "vert", defines, err);
    if (!vs) return 0;
    char *fs = read_stage(name, "frag", defines, err);
    if (!fs) { free(vs); return 0; }
    char what[160];
    snprintf(what, sizeof what, "%s.vert", name);
    GLuint v = compile(GL_VERTEX_SHADER, vs, what, err);
    snprintf(what, sizeof what, "%s.frag", name);
    GLuint fr = v ? compile(GL_FRAGMENT_SHADER, fs, what, err) : 0;
    GLuint prog = 0;
    if (v && fr) {
        prog = glCreateProgram();
        glAttachShader(prog, v);
        glAttachShader(prog, fr);
        glLinkProgram(prog);
        GLint ok = 0;
        glGetProgramiv(prog, GL_LINK_STATUS, &ok);
        if (!ok) {
            char log[400];
            glGetProgramInfoLog(prog, sizeof log, NULL, log);
            cu_error_set(err, CU_EXIT_IO, "shader %s: link: %s", name, log);
            glDeleteProgram(prog);
            prog = 0;
        }
    }
    if (v) glDeleteShader(v);
    if (fr) glDeleteShader(fr);
    if (prog && vs_out && fs_out) {
        *vs_out = vs;
        *fs_out = fs;
    } else {
        free(vs);
        free(fs);
    }
    return prog;
}

cu_shader cu_gfx_shader_load(const char *name, cu_error *err) { return cu_gfx_shader_load_variant(name, NULL, err); }

cu_shader cu_gfx_shader_load_variant(const char *name, const char *defines, cu_error *err) {
    cu_shader none = {0};
    if (!g.live || !name || strlen(name) >= 64) {
        cu_error_set(err, CU_EXIT_IO, "GFX: shader_load: not set up or bad name");
        return none;
    }
    if (!defines) defines = "";
    bool ok_defs = strlen(defines) < 128;
    for (const char *d = defines; *d && ok_defs; d++)
        ok_defs = *d == ' ' || *d == '_' || (*d >= 'A' && *d <= 'Z') || (*d >= 'a' && *d <= 'z') || (*d >= '0' && *d <= '9');
    if (!ok_defs) {
        cu_error_set(err, CU_EXIT_IO, "GFX: shader_load %s: bad defines \"%s\"", name, defines);
        return none;
    }
    int s = -1;
    for (int i = 0; i < MAX_SHADERS; i++)
        if (!g.shader[i].used) { s = i; break; }
    if (s < 0) {
        cu_error_set(err, CU_EXIT_IO, "GFX: shader pool full");
        return none;
    }
    char *vs = NULL, *fs = NULL;
    GLuint prog = build_program(name, defines, &vs, &fs, err);
    if (!prog) return none;
    shader_slot *sh = &g.shader[s];
    uint16_t gen = next_gen(sh->gen);
    memset(sh, 0, sizeof *sh);
    sh->gen = gen;
    sh->used = true;
    snprintf(sh->name, sizeof sh->name, "%s", name);
    snprintf(sh->defines, sizeof sh->defines, "%s", defines);
    sh->program = prog;
    sh->version = 1;
    sh->source_vs = vs;
    sh->source_fs = fs;
    return (cu_shader){make_id(gen, s)};
}

void cu_gfx_shader_destroy(cu_shader h) {
    int s = SHADER_SLOT(h.id);
    if (s < 0) return;
    shader_slot *sh = &g.shader[s];
    glDeleteProgram(sh->program);
    free(sh->source_vs);
    free(sh->source_fs);
    uint16_t gen = sh->gen;
    memset(sh, 0, sizeof *sh);
    sh->gen = next_gen(gen);
}

int cu_gfx_shader_reload_all(void) {
    int n = 0;
    for (int i = 0; g.live && i < MAX_SHADERS; i++) {
        shader_slot *sh = &g.shader[i];
        if (!sh->used) continue;
        cu_error err = {0};
        char *vs = read_stage(sh->name, "vert", sh->defines, &err);
        char *fs = vs ? read_stage(sh->name, "frag", sh->defines, &err) : NULL;
        bool same = vs && fs && !strcmp(vs, sh->source_vs) && !strcmp(fs, sh->source_fs);
        free(vs);
        free(fs);
        if (same) continue;
        char *nvs = NULL, *nfs = NULL;
        GLuint prog = err.msg[0] ? 0 : build_program(sh->name, sh->defines, &nvs, &nfs, &err);
        if (!prog) {
            CU_WARN(TAG, "reload %s: keeping the last good program: %s", sh->name, err.msg);
            continue;
        }
        glDeleteProgram(sh->program);
        free(sh->source_vs);
        free(sh->source_fs);
        sh->program = prog;
        sh->source_vs = nvs;
        sh->source_fs = nfs;
        sh->version++;
        n++;
        CU_INFO(TAG, "reloaded shader %s (version %u)", sh->name, sh->version);
    }
    return n;
}

uint32_t cu_gfx_shader_version(cu_shader h) {
    int s = SHADER_SLOT(h.id);
    return s < 0 ? 0 : g.shader[s].version;
}

GLuint cu_gl_program(cu_shader h) {
    int s = SHADER_SLOT(h.id);
    return s < 0 ? 0 : g.shader[s].program;
}

/* ---------------------------------------------------------------- targets */

static GLuint make_tex2d(GLint internal, GLenum format, GLenum type, int w, int h) {
    GLuint t;
    glGenTextures(1, &t);
    glBindTexture(GL_TEXTURE_2D, t);
    glTexImage2D(GL_TEXTURE_2D, 0, internal, w, h, 0, format, type, NULL);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glBindTexture(GL_TEXTURE_2D, 0);
    return t;
}

cu_target cu_gfx_target_make(int w, int h) {
    cu_target none = {0};
    if (!g.live || w <= 0 || h <= 0 || w > 16384 || h > 16384) return none;
    int s = -1;
    for (int i = 0; i < MAX_TARGETS; i++)
        if (!g.target[i].used) { s = i; break; }
    if (s < 0) return none;
    cu_gl_target_info t = {0};
    t.width = w;
    t.height = h;
    t.hdr_color = make_tex2d(GL_RGBA16F, GL_RGBA, GL_FLOAT, w, h);
    t.depth = make_tex2d(GL_DEPTH_COMPONENT32F, GL_DEPTH_COMPONENT, GL_FLOAT, w, h);
    /* The 8-bit copy holds sRGB-encoded bytes. As SRGB8_ALPHA8 storage the renderer can draw an
     * opaque frame straight into it (GL_FRAMEBUFFER_SRGB: linear blending, encoding on write)
     * without the HDR target and the present pass. Whoever samples it (the embedding API's
     * composite, with texelFetch) must get the bytes undecoded, hence the RGBA8 view; the present
     * pass and read-back work on the raw bytes with GL_FRAMEBUFFER_SRGB off. */
    t.direct = g.srgb_direct;
    if (t.direct) {
        glGenTextures(1, &t.ldr_srgb);
        glBindTexture(GL_TEXTURE_2D, t.ldr_srgb);
        glTexStorage2D(GL_TEXTURE_2D, 1, GL_SRGB8_ALPHA8, w, h);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
        glGenTextures(1, &t.ldr_color);
        glTextureView(t.ldr_color, GL_TEXTURE_2D, t.ldr_srgb, GL_RGBA8, 0, 1, 0, 1);
        glBindTexture(GL_TEXTURE_2D, t.ldr_color);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
        glBindTexture(GL_TEXTURE_2D, 0);
    } else {
        t.ldr_color = make_tex2d(GL_RGBA8, GL_RGBA, GL_UNSIGNED_BYTE, w, h);
    }
    glGenFramebuffers(1, &t.hdr_fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, t.hdr_fbo);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, t.hdr_color, 0);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_TEXTURE_2D, t.depth, 0);
    GLenum st1 = glCheckFramebufferStatus(GL_FRAMEBUFFER);
    glGenFramebuffers(1, &t.ldr_fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, t.ldr_fbo);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, t.direct ? t.ldr_srgb : t.ldr_color, 0);
    if (t.direct) glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_TEXTURE_2D, t.depth, 0);
    GLenum st2 = glCheckFramebufferStatus(GL_FRAMEBUFFER);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    target_slot *ts = &g.target[s];
    uint16_t gen = next_gen(ts->gen);
    memset(ts, 0, sizeof *ts);
    ts->gen = gen;
    ts->used = true;
    ts->hdr_valid = true; /* as before any frame: read_image reads what the texture holds */
    ts->t = t;
    cu_target h_ = {make_id(gen, s)};
    if (st1 != GL_FRAMEBUFFER_COMPLETE || st2 != GL_FRAMEBUFFER_COMPLETE) {
        CU_WARN(TAG, "target %dx%d incomplete (0x%x, 0x%x)", w, h, (unsigned)st1, (unsigned)st2);
        cu_gfx_target_destroy(h_);
        return none;
    }
    return h_;
}

void cu_gfx_target_destroy(cu_target h) {
    int s = TARGET_SLOT(h.id);
    if (s < 0) return;
    cu_gl_target_info *t = &g.target[s].t;
    glDeleteFramebuffers(1, &t->hdr_fbo);
    glDeleteFramebuffers(1, &t->ldr_fbo);
    GLuint tex[4] = {t->hdr_color, t->ldr_color, t->depth, t->ldr_srgb}; /* the view first, then its storage */
    glDeleteTextures(t->ldr_srgb ? 4 : 3, tex);
    uint16_t gen = g.target[s].gen;
    memset(&g.target[s], 0, sizeof g.target[s]);
    g.target[s].gen = next_gen(gen);
}

void cu_gl_target_set_hdr_valid(cu_target h, bool valid) {
    int s = TARGET_SLOT(h.id);
    if (s >= 0) g.target[s].hdr_valid = valid;
}

bool cu_gl_target(cu_target h, cu_gl_target_info *out) {
    int s = TARGET_SLOT(h.id);
    if (s < 0) return false;
    *out = g.target[s].t;
    return true;
}

bool cu_gfx_target_size(cu_target h, int *w, int *hh) {
    cu_gl_target_info t;
    if (!cu_gl_target(h, &t)) return false;
    *w = t.width;
    *hh = t.height;
    return true;
}

/* Read w×h pixels of the bound read framebuffer, flipping so row 0 is the top. */
static void read_flipped(int w, int h, GLenum type, size_t texel, void *out) {
    size_t row = (size_t)w * texel;
    uint8_t *tmp = malloc(row * (size_t)h);
    uint8_t *dst = out;
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, w, h, GL_RGBA, type, tmp ? (void *)tmp : out);
    if (!tmp) return; /* out of memory: leave bottom-up (never happens at these sizes) */
    for (int y = 0; y < h; y++) memcpy(dst + (size_t)y * row, tmp + (size_t)(h - 1 - y) * row, row);
    free(tmp);
}

cu_status cu_gfx_target_read_rgba8(cu_target h, uint8_t *out, cu_error *err) {
    cu_gl_target_info t;
    if (!cu_gl_target(h, &t)) {
        cu_error_set(err, CU_EXIT_IO, "GFX: read_rgba8: invalid target");
        return CU_EXIT_IO;
    }
    glBindFramebuffer(GL_READ_FRAMEBUFFER, t.ldr_fbo);
    glReadBuffer(GL_COLOR_ATTACHMENT0);
    glDisable(GL_FRAMEBUFFER_SRGB); /* the stored sRGB bytes, not decoded */
    read_flipped(t.width, t.height, GL_UNSIGNED_BYTE, 4, out);
    glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
    return 0;
}

cu_status cu_gfx_target_read_image(cu_target h, cu_image *img, cu_error *err) {
    cu_gl_target_info t;
    if (!cu_gl_target(h, &t)) {
        cu_error_set(err, CU_EXIT_IO, "GFX: read_image: invalid target");
        return CU_EXIT_IO;
    }
    if (!g.target[TARGET_SLOT(h.id)].hdr_valid) {
        cu_error_set(err, CU_EXIT_IO,
                     "GFX: read_image: the last frame was drawn straight into the 8-bit target (an opaque frame "
                     "with sky); draw it with hdr (or no_sky, use_background) to get float colour");
        return CU_EXIT_IO;
    }
    if (cu_image_alloc(img, t.width, t.height)) {
        cu_error_set(err, CU_EXIT_IO, "GFX: read_image: out of memory");
        return CU_EXIT_IO;
    }
    glBindFramebuffer(GL_READ_FRAMEBUFFER, t.hdr_fbo);
    glReadBuffer(GL_COLOR_ATTACHMENT0);
    read_flipped(t.width, t.height, GL_FLOAT, 16, img->rgba);
    glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
    return 0;
}

cu_status cu_gfx_screenshot_png(cu_target h, int w, int hh, const char *path, cu_error *err) {
    if (h.id) {
        if (!cu_gfx_target_size(h, &w, &hh)) {
            cu_error_set(err, CU_EXIT_IO, "GFX: screenshot: invalid target");
            return CU_EXIT_IO;
        }
    }
    if (w <= 0 || hh <= 0) {
        cu_error_set(err, CU_EXIT_IO, "GFX: screenshot: empty framebuffer");
        return CU_EXIT_IO;
    }
    uint8_t *px = malloc((size_t)w * (size_t)hh * 4);
    if (!px) {
        cu_error_set(err, CU_EXIT_IO, "GFX: screenshot: out of memory");
        return CU_EXIT_IO;
    }
    cu_status st = 0;
    if (h.id) {
        st = cu_gfx_target_read_rgba8(h, px, err);
    } else {
        glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
        glReadBuffer(GL_BACK);
        read_flipped(w, hh, GL_UNSIGNED_BYTE, 4, px);
    }
    if (!st) st = cu_png_write_rgba8(path, w, hh, 4, px, err);
    free(px);
    return st;
}
