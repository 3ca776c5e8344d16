/* cloud_gpu_cache.c — the layer textures: the module's GPU cache (engine/assets/texcache.h) and
 * the slots' images behind it.
 *
 * Every ring and under view is uploaded through the module's cu_gpu_cache, keyed by the set's uid
 * and generation (an edit's new images never meet the old keys) and the slot; level 0 is whatever
 * the slot shows (a full-resolution image replaces the preview under the same key). Under a finite
 * budget the CPU copy of every layer is kept, so an evicted layer is uploaded again from it.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "billboard/billboard_internal.h"
#include "core/util.h"

cu_view_key cu_clouds_layer_key_parity(const cu_view_set *vs, int k, int parity) {
    return (cu_view_key){(uint64_t)vs->uid << 32 | vs->gen, k < vs->n ? k : CU_VIEW_UNDER, parity & 1};
}

cu_view_key cu_clouds_layer_key(const cu_view_set *vs, int k) {
    return cu_clouds_layer_key_parity(vs, k, k < vs->n + 2 ? vs->slots[k].lpar : 0);
}

static uint32_t cache_upload(void *user, const cu_image *img) {
    cu_clouds *m = user;
    uint32_t id;
    double t0 = cu_wall_seconds();
    if (m->next_prepared && img == m->next_prepared_img && m->d.gpu.layer_make_prepared) {
        void *p = m->next_prepared;
        m->next_prepared = NULL;
        id = m->d.gpu.layer_make_prepared(m->d.gpu.user, img, p);
    } else {
        id = m->d.gpu.layer_make(m->d.gpu.user, img);
    }
    m->stats.layer_make_s += cu_wall_seconds() - t0;
    if (id) m->stats.textures_made++;
    return id;
}

static uint64_t cache_bytes(void *user, const cu_image *img) {
    cu_clouds *m = user;
    return m->d.gpu.layer_bytes(m->d.gpu.user, img);
}

static void cache_release(void *user, uint32_t id) {
    cu_clouds *m = user;
    if (m->d.gpu.destroy) m->d.gpu.destroy(m->d.gpu.user, id);
}

static uint32_t cache_remake(void *user, uint32_t tex, int first, uint64_t *bytes) {
    cu_clouds *m = user;
    return m->d.gpu.layer_remake(m->d.gpu.user, tex, first, bytes);
}

static void cache_evicted(void *user, cu_view_key key, uint64_t bytes) {
    cu_clouds *m = user;
    m->stats.evictions++;
    const cu_view_set *vs = NULL;
    for (int i = 0; i < m->set_count && !vs; i++)
        if (m->sets[i].uid == (uint32_t)(key.hash >> 32)) vs = &m->sets[i];
    int slot = vs ? (key.view == CU_VIEW_UNDER ? vs->n : key.view) : key.view;
    CU_EVENT("texture-evicted", CU_EVF_STR("cloud", vs ? vs->desc.name : ""), CU_EVF_INT("slot", slot),
             CU_EVF_INT("generation", (uint32_t)key.hash), CU_EVF_INT("bytes", bytes));
}

/* Every layer through the GPU cache; no budget = no limit (the default: nothing evicts). */
bool cu_clouds_gpu_cache_make(cu_clouds *m) {
    m->gbounded = m->d.gpu_budget_bytes > 0;
    m->gcache = cu_gpu_cache_make(&(cu_gpu_cache_desc){
        .budget_bytes = m->gbounded ? m->d.gpu_budget_bytes : UINT64_MAX / 4,
        .bytes_per_texel = 11, /* RGBA16F (8) + mip chain (a third), rounded up */
        .bytes = m->d.gpu.layer_bytes ? cache_bytes : NULL,
        .upload = cache_upload, .release = cache_release, .evicted = cache_evicted, .user = m,
        .remake = m->d.gpu.layer_remake ? cache_remake : NULL});
    return m->gcache != NULL;
}

static void gpu_note_peak(cu_clouds *m) {
    uint64_t b = cu_gpu_cache_query_stats(m->gcache).bytes;
    if (b > m->gpu_max_bytes) m->gpu_max_bytes = b;
}

/* ---- mip trimming (docs/sky_scale.md §2) ----
 * A quad's texels per pixel are at least r · w for a layer of w texels (cloud_quads.c: r is the
 * metres of the quad under one pixel, at least, over the quad's side). A trilinear fetch there
 * reads levels floor(log2(r·w)) and up, so a layer keeps levels floor(log2(r·w)) − 1 .. (one level
 * finer than needed: the GPU's own level selection may round or approximate ρ below the exact
 * value), and only as far as level 0 of the trimmed texture is an exact halving of its size (so
 * the GPU's level of detail there is exactly the full texture's minus first). */
bool cu_clouds_trim_on(const cu_clouds *m) {
    return m->gcache && m->d.gpu.layer_remake && !m->d.keep_all_mips && m->cull && m->view_h > 0 && m->tan_half > 0;
}

int cu_clouds_trim_first(const cu_view_slot *sl, double r) {
    int w = sl->tex_w, h = sl->tex_h;
    if (!(r > 0) || w <= 0 || h <= 0) return 0;
    double lod = log2(r * (double)(w > h ? w : h));
    if (!(lod >= 2)) return 0;
    int first = lod > 30 ? 30 : (int)floor(lod) - 1;
    int k = 0;
    while (k < first && ((w >> k) & 1) == 0 && ((h >> k) & 1) == 0 && (w >> (k + 1)) > 0 && (h >> (k + 1)) > 0) k++;
    return k;
}

/* Remake slot k's resident layer for ratio r (nothing when it is not resident). */
static void trim_slot(cu_clouds *m, cu_view_set *vs, int k, double r) {
    int want = cu_clouds_trim_first(&vs->slots[k], r);
    for (int par = 0; par < 2; par++) { /* the shown layer and, while it fades out, the old one */
        cu_view_key key = cu_clouds_layer_key_parity(vs, k, par);
        int cur = cu_gpu_cache_first(m->gcache, key);
        if (cur >= 0 && want != cur) cu_gpu_cache_trim(m->gcache, key, want);
    }
}

void cu_clouds_trim_set(cu_clouds *m, cu_view_set *vs) {
    double r = vs->mip_r;
    bool changed = false;
    if (!vs->mip_known || r < vs->mip_ratio) {
        /* first seen, or nearer than it is trimmed for: finer levels come back now */
        vs->mip_ratio = vs->mip_known ? r : r / sqrt(2.0);
        vs->mip_known = true;
        vs->mip_win_n = 0;
        changed = true;
    } else {
        vs->mip_win_min = vs->mip_win_n == 0 ? r : fmin(vs->mip_win_min, r);
        int frames = m->d.trim_frames > 0 ? m->d.trim_frames : 30;
        if (++vs->mip_win_n >= frames) {
            /* farther for a whole window: trim for its nearest, half a level short of it */
            double t = vs->mip_win_min / sqrt(2.0);
            if (t > vs->mip_ratio) vs->mip_ratio = t, changed = true;
            vs->mip_win_n = 0;
        }
    }
    if (!changed && !vs->mip_dirty) return;
    vs->mip_dirty = false;
    for (int k = 0; k <= vs->n; k++)
        if (vs->slots[k].state == SLOT_READY) trim_slot(m, vs, k, vs->mip_ratio);
}

/* The texture of slot k for this frame (cu_clouds_quads call qf): pinned, found, or uploaded again
 * from the CPU copy when the budget had evicted it; 0 when it cannot be (not baked, no copy, the
 * upload failed). Resolved once per frame per slot. */
uint32_t cu_clouds_layer_tex(cu_clouds *m, cu_view_set *vs, int k, uint64_t qf, bool *ready) {
    cu_view_slot *sl = &vs->slots[k];
    *ready = false;
    if (!m->gcache || sl->state != SLOT_READY) return 0;
    if (sl->res_frame == qf) {
        *ready = sl->res_ready;
        return sl->res_tex;
    }
    cu_view_key key = cu_clouds_layer_key(vs, k);
    if (sl->pin_frame != qf) {
        cu_gpu_cache_pin(m->gcache, key); /* pinned before use: nothing later this frame evicts it */
        sl->pin_frame = qf;
    }
    uint32_t id = cu_gpu_cache_find(m->gcache, key);
    if (!id && sl->img.rgba) {
        id = cu_gpu_cache_upload(m->gcache, key, &sl->img);
        if (id) {
            if (sl->uploaded) {
                m->stats.reuploads++;
                CU_EVENT("texture-reuploaded", CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("slot", k),
                         CU_EVF_INT("generation", vs->gen));
            }
            sl->uploaded = true;
            gpu_note_peak(m);
        }
    }
    if (id && vs->mip_known && cu_clouds_trim_on(m)) {
        /* the levels the set is trimmed for, whatever the set pass could not do (an upload again
         * after an eviction; levels that did not come back to an unpinned layer): pinned now */
        int want = cu_clouds_trim_first(sl, vs->mip_ratio);
        if (cu_gpu_cache_first(m->gcache, key) != want) id = cu_gpu_cache_trim(m->gcache, key, want);
    }
    sl->res_frame = qf;
    sl->res_tex = id;
    sl->res_ready = id && (!m->d.gpu.layer_ready || m->d.gpu.layer_ready(m->d.gpu.user, id));
    *ready = sl->res_ready;
    return id;
}

void cu_clouds_slot_store(cu_clouds *m, cu_view_set *vs, int k, cu_image *img) {
    cu_view_slot *sl = &vs->slots[k];
    cu_image_free(&sl->img);
    bool layer = k <= vs->n; /* ring views and the under view are drawn */
    sl->tex_w = img->width;
    sl->tex_h = img->height;
    if (layer) vs->mip_dirty = true; /* trimmed like the set's other layers at the next quads */
    sl->uploaded = false;
    sl->res_frame = 0; /* resolved again at the next quads */
    if (layer && m->gcache) {
        /* uploaded now (swapping a preview behind the same key) when the budget has room; else
         * at the first frame that needs it. A refused upload must not leave the old image up. */
        cu_view_key key = cu_clouds_layer_key(vs, k);
        sl->uploaded = cu_gpu_cache_upload(m->gcache, key, img) != 0;
        if (!sl->uploaded) cu_gpu_cache_evict(m->gcache, key);
        else gpu_note_peak(m);
    }
    bool keep = k >= vs->n || m->d.keep_images || !m->gcache || m->gbounded;
    if (keep) {
        sl->img = *img;
    } else {
        cu_image_free(img);
    }
    memset(img, 0, sizeof *img);
    sl->lit = cu_v3_norm(cu_v3_from(vs->sun.direction)); /* a job's store sets its own light's */
    sl->state = SLOT_READY;
    sl->level = 2;
    if (k >= vs->n) vs->version++;
    cu_clouds_set_refresh(vs);
    cu_clouds_plan_refresh(m, vs);
}

void cu_clouds_slot_fade_end(cu_clouds *m, cu_view_set *vs, int k) {
    cu_view_slot *sl = &vs->slots[k];
    if (!sl->fading) return;
    sl->fading = false;
    sl->prev_tex = 0;
    sl->prev_res_frame = 0;
    if (m->gcache) cu_gpu_cache_evict(m->gcache, cu_clouds_layer_key_parity(vs, k, sl->lpar ^ 1));
}

void cu_clouds_slot_store_relit(cu_clouds *m, cu_view_set *vs, int k, cu_image *img, cu_v3 lit) {
    cu_view_slot *sl = &vs->slots[k];
    bool layer = k <= vs->n;
    /* a fade still running ends here (the dispatch does not relight a fading slot, so this is a
     * relit image that was already in flight): its old layer goes, the shown one fades out */
    cu_clouds_slot_fade_end(m, vs, k);
    bool shown = sl->state == SLOT_READY && sl->level >= 2;
    bool fade = layer && shown && m->fade_time > 0;
    if (fade && m->gcache) fade = cu_gpu_cache_find(m->gcache, cu_clouds_layer_key(vs, k)) != 0;
    if (fade) {
        sl->prev_lit = sl->lit;
        sl->lpar ^= 1; /* the old layer stays resident under the other parity */
    } else if (m->gcache && layer) {
        cu_gpu_cache_evict(m->gcache, cu_clouds_layer_key(vs, k));
    }
    cu_clouds_slot_store(m, vs, k, img);
    sl->lit = lit;
    if (fade) {
        sl->fading = true;
        sl->fade_t0 = m->time;
        m->fades = true;
    }
}

cu_clouds_gpu_stats cu_clouds_query_gpu(const cu_clouds *m) {
    cu_clouds_gpu_stats r = {0};
    if (!m || !m->gcache) return r;
    cu_gpu_cache_stats s = cu_gpu_cache_query_stats(m->gcache);
    r.bytes = s.bytes;
    r.pinned_bytes = s.pinned_bytes;
    r.budget_bytes = m->gbounded ? s.budget_bytes : 0;
    r.max_bytes = m->gpu_max_bytes;
    r.resident = s.count;
    r.pinned = s.pinned;
    r.uploads = s.uploads;
    r.evictions = s.evictions;
    r.reuploads = m->stats.reuploads;
    r.over_budget = s.over_budget;
    r.trims = s.trims;
    r.grows = s.grows;
    r.full_bytes = r.bytes;
    if (m->d.gpu.layer_bytes && s.trims > 0) /* nothing was ever trimmed: every layer is whole */
        for (int i = 0; i < m->set_count; i++) {
            const cu_view_set *vs = &m->sets[i];
            for (int k = 0; vs->slots && k <= vs->n; k++)
                for (int par = 0; par < 2; par++) {
                    cu_view_key key = cu_clouds_layer_key_parity(vs, k, par);
                    int first = cu_gpu_cache_first(m->gcache, key);
                    if (first > 0) {
                        const cu_view_slot *sl = &vs->slots[k];
                        cu_image dims = {.width = sl->tex_w, .height = sl->tex_h};
                        r.full_bytes += m->d.gpu.layer_bytes(m->d.gpu.user, &dims) - cu_gpu_cache_bytes(m->gcache, key);
                    }
                }
        }
    return r;
}

cu_clouds_textures cu_clouds_query_textures(const cu_clouds *m) {
    cu_clouds_textures t = {0};
    if (!m) return t;
    for (int i = 0; i < m->set_count; i++) {
        const cu_view_set *vs = &m->sets[i];
        for (int k = 0; vs->slots && k < vs->n + 2; k++) t.images += vs->slots[k].img.rgba != NULL;
    }
    t.layers = m->gcache ? cu_gpu_cache_query_stats(m->gcache).count : 0;
    t.shadow_maps = m->shadow_tex != 0;
    t.layers_made = m->stats.textures_made;
    return t;
}

/* A worker's prepared layer goes with the first upload of its image (the store's own); when the
 * store uploads nothing (no room under the budget) it is freed, and a later upload encodes. */
static void prepared_drop(cu_clouds *m) {
    if (m->next_prepared && m->d.gpu.layer_prepared_free) m->d.gpu.layer_prepared_free(m->d.gpu.user, m->next_prepared);
    m->next_prepared = NULL;
    m->next_prepared_img = NULL;
}

void cu_clouds_slot_store_prepared(cu_clouds *m, cu_view_set *vs, int k, cu_image *img, void *prepared) {
    m->next_prepared = prepared;
    m->next_prepared_img = img;
    cu_clouds_slot_store(m, vs, k, img);
    prepared_drop(m);
}

void cu_clouds_slot_store_relit_prepared(cu_clouds *m, cu_view_set *vs, int k, cu_image *img, cu_v3 lit, void *prepared) {
    m->next_prepared = prepared;
    m->next_prepared_img = img;
    cu_clouds_slot_store_relit(m, vs, k, img, lit);
    prepared_drop(m);
}
