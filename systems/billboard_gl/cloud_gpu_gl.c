/* cloud_gpu_gl.c — see cloud_gpu_gl.h. */
#include "billboard_gl/cloud_gpu_gl.h"

#include <stdlib.h>
#include <string.h>

#include "assets/disk_cache.h"

#include "core/image.h"
#include "core/texenc.h"
#include "gfx/gfx.h"

int cu_clouds_texenc_format(int texture_format) {
    return texture_format == CU_TEXTURE_LA_RGTC ? CU_TEXENC_LA_RGTC : texture_format == CU_TEXTURE_BC3 ? CU_TEXENC_BC3 : 0;
}

uint64_t cu_clouds_layer_gpu_bytes(int texture_format, int w, int h) {
    int f = cu_clouds_texenc_format(texture_format);
    if (f) return cu_texenc_bytes(f, w, h, 0);
    return (uint64_t)w * (uint64_t)h * 11u; /* RGBA16F (8) + mip chain (a third), rounded up */
}

/* The encoded layer of src: from the cache when it holds one (verified by the disk cache's
 * checksum, then parsed), else encoded now and stored. */
static cu_status encode_cached(cu_clouds_gl_layers *cfg, const cu_image *src, int f, cu_texenc *e) {
    cu_error err = {0};
    if (!cfg || !cfg->cache) return cu_texenc_encode(src, f, e, &err);
    uint64_t key = cu_cache_fnv1a64(src->rgba, (size_t)src->width * (size_t)src->height * 4 * sizeof(float),
                                    CU_CACHE_FNV_OFFSET);
    int head[3] = {f, src->width, src->height};
    key = cu_cache_fnv1a64(head, sizeof head, key);
    cu_cache_entry ce;
    if (cu_disk_cache_get(cfg->cache, key, CU_CACHE_FULL, &ce) == CU_CACHE_HIT) {
        void *data = NULL;
        size_t n = 0;
        bool ok = cu_cache_entry_read(&ce, "layer.ctex", &data, &n, &err) == 0 &&
                  cu_texenc_unpack(data, n, e, &err) == 0;
        free(data);
        cu_cache_entry_free(&ce);
        if (ok && e->format == (f & ~CU_TEXENC_SPLIT) && (e->decode[3] > 1.5) == (f == (CU_TEXENC_LA_RGTC | CU_TEXENC_SPLIT)) &&
            e->width == src->width && e->height == src->height) {
            __atomic_fetch_add(&cfg->cache_hits, 1, __ATOMIC_RELAXED); /* workers too (layer_prepare) */
            return 0;
        }
        if (ok) cu_texenc_free(e);
    }
    cu_status st = cu_texenc_encode(src, f, e, &err);
    if (st) return st;
    __atomic_fetch_add(&cfg->encoded, 1, __ATOMIC_RELAXED);
    unsigned char *bytes = NULL;
    size_t n = 0;
    if (cu_texenc_pack(e, &bytes, &n, &err) == 0 &&
        cu_disk_cache_put(cfg->cache, key, CU_CACHE_FULL, (cu_cache_file[]){{"layer.ctex", bytes, n, NULL}}, 1, &err))
        CU_WARN("CLOUDS", "encoded layer not stored: %s", err.msg);
    free(bytes);
    return 0;
}

/* ---- the encoded layers kept for trimming: texture id → cu_texenc (a short array; a layer's copy
 * leaves with its texture) ---- */
struct cu_clouds_gl_kept {
    uint32_t id;
    cu_texenc e;
};

static int kept_find(const cu_clouds_gl_layers *cfg, uint32_t id) {
    for (int i = 0; i < cfg->kept_count; i++)
        if (cfg->kept[i].id == id) return i;
    return -1;
}

/* Takes e (zeroed) into the copies kept under id; false (e untouched) when out of memory. */
static bool kept_add(cu_clouds_gl_layers *cfg, uint32_t id, cu_texenc *e) {
    if (cfg->kept_count == cfg->kept_cap) {
        int cap = cfg->kept_cap ? 2 * cfg->kept_cap : 64;
        struct cu_clouds_gl_kept *n = realloc(cfg->kept, (size_t)cap * sizeof *n);
        if (!n) return false;
        cfg->kept = n;
        cfg->kept_cap = cap;
    }
    cfg->kept[cfg->kept_count++] = (struct cu_clouds_gl_kept){id, *e};
    cfg->kept_bytes += e->bytes;
    memset(e, 0, sizeof *e);
    return true;
}

static void kept_drop(cu_clouds_gl_layers *cfg, uint32_t id) {
    int i = kept_find(cfg, id);
    if (i < 0) return;
    cfg->kept_bytes -= cfg->kept[i].e.bytes;
    cu_texenc_free(&cfg->kept[i].e);
    cfg->kept[i] = cfg->kept[--cfg->kept_count];
    if (cfg->kept_count == 0) { /* the module's last layer went: nothing left to free later */
        free(cfg->kept);
        cfg->kept = NULL;
        cfg->kept_cap = 0;
    }
}

/* The encoder's format for texture_format (0: RGBA16F, not encoded), with the split ambient layout. */
static int layer_format(const cu_clouds_gl_layers *cfg, int texture_format) {
    int f = cu_clouds_texenc_format(texture_format);
    return f && cfg && cfg->split ? f | CU_TEXENC_SPLIT : f;
}

/* The layer as texture_format (0: RGBA16F), as baked (per unit I0). */
static uint32_t make_layer(cu_clouds_gl_layers *cfg, int texture_format, const cu_image *img) {
    int f = layer_format(cfg, texture_format);
    if (!f) return cu_gfx_texture_make_layer(img).id;
    uint32_t id = 0;
    cu_texenc e;
    if (encode_cached(cfg, img, f, &e) == 0) id = cu_gfx_texture_make_encoded(&e, 0).id;
    if (id && cfg && cfg->trim) kept_add(cfg, id, &e);
    cu_texenc_free(&e);
    return id;
}

/* Layer `id` again with levels first.. only, from its kept encoded copy, uploaded now (it
 * replaces the one on show in the same frame); 0 when there is no copy or it cannot be made. */
static uint32_t gpu_layer_remake(void *user, uint32_t id, int first, uint64_t *bytes) {
    cu_clouds_gl_layers *cfg = user;
    int i = cfg ? kept_find(cfg, id) : -1;
    if (i < 0 || first < 0 || first >= cfg->kept[i].e.levels) return 0;
    const cu_texenc *e = &cfg->kept[i].e;
    cu_texture t = cu_gfx_texture_make_encoded(e, first);
    if (!t.id) return 0;
    if (!cu_gfx_texture_flush(t)) {
        cu_gfx_texture_destroy(t);
        return 0;
    }
    *bytes = cu_texenc_bytes(e->format, e->width, e->height, first);
    cfg->kept[i].id = t.id; /* the copy follows the new texture; the old one is destroyed next */
    return t.id;
}

/* ---- encoding on the job workers (cu_clouds_gpu.layer_prepare), the upload on the main thread ---- */
static void *gpu_layer_prepare(void *user, const cu_image *img) {
    cu_clouds_gl_layers *cfg = user;
    int f = layer_format(cfg, cfg->format);
    cu_texenc *e = f ? malloc(sizeof *e) : NULL;
    if (!e) return NULL;
    if (encode_cached(cfg, img, f, e)) {
        free(e);
        return NULL;
    }
    return e;
}

static void gpu_layer_prepared_free(void *user, void *prepared) {
    (void)user;
    cu_texenc_free(prepared);
    free(prepared);
}

static uint32_t gpu_layer_make_prepared(void *user, const cu_image *img, void *prepared) {
    cu_clouds_gl_layers *cfg = user;
    cu_texenc *e = prepared;
    if (!e) return make_layer(cfg, cfg->format, img);
    uint32_t id = cu_gfx_texture_make_encoded(e, 0).id;
    if (id && cfg->trim) kept_add(cfg, id, e);
    gpu_layer_prepared_free(cfg, e);
    return id;
}

static uint32_t gpu_layer(void *user, const cu_image *img) {
    (void)user;
    return make_layer(NULL, CU_TEXTURE_RGBA16F, img);
}

static uint32_t gpu_layer_fmt(void *user, const cu_image *img) {
    cu_clouds_gl_layers *cfg = user;
    return make_layer(cfg, cfg->format, img);
}

static uint64_t gpu_layer_bytes(void *user, const cu_image *img) {
    const cu_clouds_gl_layers *cfg = user;
    return cu_clouds_layer_gpu_bytes(cfg->format, img->width, img->height);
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

static void gpu_layer_destroy(void *user, uint32_t id) {
    kept_drop(user, id);
    cu_gfx_texture_destroy((cu_texture){id});
}

/* A layer is drawn once engine/gfx has uploaded it (cu_gfx_frame_begin, under its byte budget). */
static bool gpu_layer_ready(void *user, uint32_t id) {
    (void)user;
    return cu_gfx_texture_state((cu_texture){id}) == CU_RES_VALID;
}

cu_clouds_gpu cu_clouds_gpu_gl(void) {
    return (cu_clouds_gpu){gpu_layer, gpu_shadow, gpu_shadow_update, gpu_destroy, NULL, gpu_layer_ready, NULL, NULL,
                           NULL, NULL, NULL};
}

cu_clouds_gpu cu_clouds_gpu_gl_layers(const cu_clouds_gl_layers *cfg) {
    return (cu_clouds_gpu){gpu_layer_fmt, gpu_shadow, gpu_shadow_update, gpu_layer_destroy, (void *)cfg,
                           gpu_layer_ready, gpu_layer_bytes, gpu_layer_remake,
                           cu_clouds_texenc_format(cfg->format) && !cfg->encode_on_main ? gpu_layer_prepare : NULL,
                           gpu_layer_make_prepared,
                           gpu_layer_prepared_free};
}
