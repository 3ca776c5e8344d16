/* texcache.c — see texcache.h. Both caches keep their entries in a slot array (slot index +
 * generation = handle) with an open-addressing index from key to slot; LRU order is a use tick
 * per slot, and eviction scans for the smallest tick (evictions are rare next to lookups). */
#include "assets/texcache.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "assets/disk_cache.h"
#include "assets/events.h"

/* ---- key index (open addressing, linear probing, backward-shift deletion) ------------------------ */

typedef struct keymap {
    cu_view_key *keys;
    int *vals;      /* slot, -1 = empty */
    int cap, count; /* cap is a power of two */
} keymap;

static bool key_eq(cu_view_key a, cu_view_key b) { return a.hash == b.hash && a.view == b.view && a.level == b.level; }

static uint32_t key_hash(cu_view_key k) {
    uint64_t h = k.hash ^ ((uint64_t)(uint32_t)k.view * 0x9e3779b97f4a7c15ull) ^ ((uint64_t)(uint32_t)k.level << 47);
    h ^= h >> 33;
    h *= 0xff51afd7ed558ccdull;
    h ^= h >> 33;
    return (uint32_t)h;
}

static bool km_grow(keymap *m) {
    int ncap = m->cap ? m->cap * 2 : 64;
    cu_view_key *nk = malloc((size_t)ncap * sizeof *nk);
    int *nv = malloc((size_t)ncap * sizeof *nv);
    if (!nk || !nv) {
        free(nk);
        free(nv);
        return false;
    }
    for (int i = 0; i < ncap; i++) nv[i] = -1;
    for (int i = 0; i < m->cap; i++) {
        if (m->vals[i] < 0) continue;
        uint32_t j = key_hash(m->keys[i]) & (uint32_t)(ncap - 1);
        while (nv[j] >= 0) j = (j + 1) & (uint32_t)(ncap - 1);
        nk[j] = m->keys[i];
        nv[j] = m->vals[i];
    }
    free(m->keys);
    free(m->vals);
    m->keys = nk;
    m->vals = nv;
    m->cap = ncap;
    return true;
}

static int km_find(const keymap *m, cu_view_key k) {
    if (!m->cap) return -1;
    uint32_t mask = (uint32_t)(m->cap - 1), j = key_hash(k) & mask;
    while (m->vals[j] >= 0) {
        if (key_eq(m->keys[j], k)) return m->vals[j];
        j = (j + 1) & mask;
    }
    return -1;
}

static bool km_set(keymap *m, cu_view_key k, int v) {
    if ((m->count + 1) * 2 > m->cap && !km_grow(m)) return false;
    uint32_t mask = (uint32_t)(m->cap - 1), j = key_hash(k) & mask;
    while (m->vals[j] >= 0) {
        if (key_eq(m->keys[j], k)) {
            m->vals[j] = v;
            return true;
        }
        j = (j + 1) & mask;
    }
    m->keys[j] = k;
    m->vals[j] = v;
    m->count++;
    return true;
}

static void km_del(keymap *m, cu_view_key k) {
    if (!m->cap) return;
    uint32_t mask = (uint32_t)(m->cap - 1), j = key_hash(k) & mask;
    while (m->vals[j] >= 0 && !key_eq(m->keys[j], k)) j = (j + 1) & mask;
    if (m->vals[j] < 0) return;
    m->vals[j] = -1;
    m->count--;
    /* Backward shift: re-place the rest of the cluster. */
    for (uint32_t i = (j + 1) & mask; m->vals[i] >= 0; i = (i + 1) & mask) {
        cu_view_key rk = m->keys[i];
        int rv = m->vals[i];
        m->vals[i] = -1;
        uint32_t t = key_hash(rk) & mask;
        while (m->vals[t] >= 0) t = (t + 1) & mask;
        m->keys[t] = rk;
        m->vals[t] = rv;
    }
}

static void km_free(keymap *m) {
    free(m->keys);
    free(m->vals);
    memset(m, 0, sizeof *m);
}

/* ---- CPU cache ---------------------------------------------------------------------------------- */

typedef struct cpu_slot {
    cu_view_key key;
    cu_image *img;     /* NULL = free slot */
    uint64_t bytes, tick;
    int refs;
    uint16_t gen;
    bool detached;     /* replaced or invalidated: not in the index, freed at the last release */
} cpu_slot;

struct cu_cpu_cache {
    pthread_mutex_t lock;
    cu_cpu_cache_desc desc;
    cpu_slot *slots;
    int nslots;
    keymap index;
    uint64_t tick;
    cu_cpu_cache_stats st;
};

cu_cpu_cache *cu_cpu_cache_make(const cu_cpu_cache_desc *d) {
    cu_cpu_cache *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->desc = d ? *d : (cu_cpu_cache_desc){0};
    if (!c->desc.max_bytes) c->desc.max_bytes = (uint64_t)512 << 20;
    c->st.max_bytes = c->desc.max_bytes;
    pthread_mutex_init(&c->lock, NULL);
    return c;
}

static void cpu_slot_free(cu_cpu_cache *c, cpu_slot *s) {
    c->st.bytes -= s->bytes;
    c->st.count--;
    cu_image_free(s->img);
    free(s->img);
    s->img = NULL;
    s->refs = 0;
    s->detached = false;
    s->gen = (uint16_t)(s->gen + 1 ? s->gen + 1 : 1);
}

void cu_cpu_cache_destroy(cu_cpu_cache *c) {
    if (!c) return;
    for (int i = 0; i < c->nslots; i++)
        if (c->slots[i].img) cpu_slot_free(c, &c->slots[i]);
    free(c->slots);
    km_free(&c->index);
    pthread_mutex_destroy(&c->lock);
    free(c);
}

static cu_cpu_view cpu_handle(int slot, uint16_t gen) { return (cu_cpu_view){(uint32_t)gen << 16 | (uint32_t)(slot + 1)}; }

static cpu_slot *cpu_lookup(cu_cpu_cache *c, cu_cpu_view v) {
    int slot = (int)(v.id & 0xffff) - 1;
    if (v.id == 0 || slot < 0 || slot >= c->nslots) return NULL;
    cpu_slot *s = &c->slots[slot];
    if (!s->img || s->gen != (uint16_t)(v.id >> 16)) return NULL;
    return s;
}

static void cpu_evict(cu_cpu_cache *c) {
    while (c->st.bytes > c->desc.max_bytes) {
        int best = -1;
        for (int i = 0; i < c->nslots; i++) {
            cpu_slot *s = &c->slots[i];
            if (!s->img || s->refs > 0 || s->detached) continue;
            if (best < 0 || s->tick < c->slots[best].tick) best = i;
        }
        if (best < 0) break; /* everything left is acquired */
        km_del(&c->index, c->slots[best].key);
        cpu_slot_free(c, &c->slots[best]);
        c->st.evictions++;
    }
}

static void cpu_detach(cu_cpu_cache *c, int slot) {
    cpu_slot *s = &c->slots[slot];
    km_del(&c->index, s->key);
    if (s->refs > 0) s->detached = true;
    else cpu_slot_free(c, s);
}

bool cu_cpu_cache_put(cu_cpu_cache *c, cu_view_key key, cu_image *img) {
    cu_image *own = malloc(sizeof *own);
    if (!own) {
        cu_image_free(img);
        return false;
    }
    *own = *img;
    memset(img, 0, sizeof *img);
    pthread_mutex_lock(&c->lock);
    int slot = -1;
    for (int i = 0; i < c->nslots; i++)
        if (!c->slots[i].img) {
            slot = i;
            break;
        }
    if (slot < 0 && c->nslots < 0xfffe) {
        cpu_slot *ns = realloc(c->slots, (size_t)(c->nslots + 1) * sizeof *ns);
        if (ns) {
            c->slots = ns;
            memset(&ns[c->nslots], 0, sizeof *ns);
            ns[c->nslots].gen = 1;
            slot = c->nslots++;
        }
    }
    int old = km_find(&c->index, key);
    if (slot < 0 || !km_set(&c->index, key, slot)) {
        pthread_mutex_unlock(&c->lock);
        cu_image_free(own);
        free(own);
        return false;
    }
    if (old >= 0) {
        /* The index already points to the new slot; retire the old image. */
        cpu_slot *o = &c->slots[old];
        if (o->refs > 0) o->detached = true;
        else cpu_slot_free(c, o);
    }
    cpu_slot *s = &c->slots[slot];
    s->key = key;
    s->img = own;
    s->bytes = (uint64_t)(own->width > 0 ? own->width : 0) * (uint64_t)(own->height > 0 ? own->height : 0) * 16u;
    s->tick = ++c->tick;
    s->refs = 0;
    s->detached = false;
    c->st.bytes += s->bytes;
    c->st.count++;
    c->st.puts++;
    cpu_evict(c);
    pthread_mutex_unlock(&c->lock);
    return true;
}

cu_cpu_view cu_cpu_cache_acquire(cu_cpu_cache *c, cu_view_key key) {
    pthread_mutex_lock(&c->lock);
    int slot = km_find(&c->index, key);
    cu_cpu_view v = {0};
    if (slot >= 0) {
        cpu_slot *s = &c->slots[slot];
        s->refs++;
        s->tick = ++c->tick;
        c->st.hits++;
        c->st.acquired++;
        v = cpu_handle(slot, s->gen);
    } else {
        c->st.misses++;
    }
    pthread_mutex_unlock(&c->lock);
    return v;
}

const cu_image *cu_cpu_cache_image(cu_cpu_cache *c, cu_cpu_view v) {
    pthread_mutex_lock(&c->lock);
    cpu_slot *s = cpu_lookup(c, v);
    const cu_image *img = s && s->refs > 0 ? s->img : NULL;
    pthread_mutex_unlock(&c->lock);
    return img;
}

void cu_cpu_cache_release(cu_cpu_cache *c, cu_cpu_view v) {
    pthread_mutex_lock(&c->lock);
    cpu_slot *s = cpu_lookup(c, v);
    if (s && s->refs > 0) {
        s->refs--;
        c->st.acquired--;
        if (s->refs == 0 && s->detached) cpu_slot_free(c, s);
        else if (s->refs == 0) cpu_evict(c);
    }
    pthread_mutex_unlock(&c->lock);
}

bool cu_cpu_cache_contains(cu_cpu_cache *c, cu_view_key key) {
    pthread_mutex_lock(&c->lock);
    bool r = km_find(&c->index, key) >= 0;
    pthread_mutex_unlock(&c->lock);
    return r;
}

int cu_cpu_cache_invalidate(cu_cpu_cache *c, uint64_t hash) {
    pthread_mutex_lock(&c->lock);
    int n = 0;
    for (int i = 0; i < c->nslots; i++) {
        cpu_slot *s = &c->slots[i];
        if (s->img && !s->detached && s->key.hash == hash) {
            cpu_detach(c, i);
            n++;
        }
    }
    pthread_mutex_unlock(&c->lock);
    return n;
}

cu_cpu_cache_stats cu_cpu_cache_query_stats(cu_cpu_cache *c) {
    pthread_mutex_lock(&c->lock);
    cu_cpu_cache_stats s = c->st;
    pthread_mutex_unlock(&c->lock);
    return s;
}

cu_status cu_cpu_cache_load_png(cu_cpu_cache *c, cu_view_key key, const struct cu_cache_entry *e, const char *name,
                                cu_error *err) {
    bool listed = false;
    for (int i = 0; i < e->file_count && !listed; i++) listed = strcmp(e->files[i].name, name) == 0;
    if (!listed) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: no file '%s' in the entry", e->dir, name);
        return CU_EXIT_INPUT;
    }
    char p[CU_CACHE_PATH_MAX + 128];
    cu_cache_entry_path(e, name, p, sizeof p);
    cu_image img = {0};
    cu_status st = cu_image_read_png(&img, p, err);
    if (st) return st;
    if (!cu_cpu_cache_put(c, key, &img)) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory for the decoded view", p);
        return CU_EXIT_IO;
    }
    return 0;
}

/* ---- GPU cache ---------------------------------------------------------------------------------- */

typedef struct gpu_slot {
    cu_view_key key;
    uint32_t tex;       /* 0 = free slot */
    uint64_t bytes, tick, pin_frame;
    int first;          /* the first mip level the texture holds (cu_gpu_cache_trim) */
} gpu_slot;

struct cu_gpu_cache {
    cu_gpu_cache_desc desc;
    gpu_slot *slots;
    int nslots;
    keymap index;
    keymap pins;        /* keys pinned this frame (resident or not); value unused */
    uint64_t tick, frame;
    cu_gpu_cache_stats st;
};

cu_gpu_cache *cu_gpu_cache_make(const cu_gpu_cache_desc *d) {
    if (!d || !d->upload || !d->release) return NULL;
    cu_gpu_cache *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->desc = *d;
    if (!c->desc.budget_bytes) c->desc.budget_bytes = (uint64_t)256 << 20;
    if (c->desc.bytes_per_texel <= 0) c->desc.bytes_per_texel = 4;
    c->st.budget_bytes = c->desc.budget_bytes;
    c->frame = 1;
    return c;
}

static bool gpu_pinned(const cu_gpu_cache *c, const gpu_slot *s) { return s->pin_frame == c->frame; }

static void gpu_slot_release(cu_gpu_cache *c, gpu_slot *s) {
    c->desc.release(c->desc.user, s->tex);
    c->st.bytes -= s->bytes;
    if (gpu_pinned(c, s)) c->st.pinned_bytes -= s->bytes, c->st.pinned--;
    c->st.count--;
    s->tex = 0;
    s->pin_frame = 0;
}

void cu_gpu_cache_destroy(cu_gpu_cache *c) {
    if (!c) return;
    for (int i = 0; i < c->nslots; i++)
        if (c->slots[i].tex) gpu_slot_release(c, &c->slots[i]);
    free(c->slots);
    km_free(&c->index);
    km_free(&c->pins);
    free(c);
}

void cu_gpu_cache_begin_frame(cu_gpu_cache *c) {
    c->frame++;
    c->st.pinned = 0;
    c->st.pinned_bytes = 0;
    km_free(&c->pins);
}

void cu_gpu_cache_pin(cu_gpu_cache *c, cu_view_key key) {
    if (km_find(&c->pins, key) < 0) km_set(&c->pins, key, 0);
    int slot = km_find(&c->index, key);
    if (slot >= 0 && !gpu_pinned(c, &c->slots[slot])) {
        c->slots[slot].pin_frame = c->frame;
        c->st.pinned++;
        c->st.pinned_bytes += c->slots[slot].bytes;
    }
}

void cu_gpu_cache_pin_ring(cu_gpu_cache *c, uint64_t hash, int level, int n, int front, int radius) {
    if (n > 0) {
        if (radius < 0) radius = 0;
        if (2 * radius + 1 > n) radius = n / 2; /* the whole ring; pins are deduplicated */
        for (int k = -radius; k <= radius; k++) {
            int v = ((front + k) % n + n) % n;
            cu_gpu_cache_pin(c, (cu_view_key){hash, v, level});
        }
    }
    cu_gpu_cache_pin(c, (cu_view_key){hash, CU_VIEW_UNDER, level});
}

bool cu_gpu_cache_is_pinned(cu_gpu_cache *c, cu_view_key key) { return km_find(&c->pins, key) >= 0; }

uint32_t cu_gpu_cache_find(cu_gpu_cache *c, cu_view_key key) {
    int slot = km_find(&c->index, key);
    if (slot < 0) {
        c->st.misses++;
        return 0;
    }
    c->slots[slot].tick = ++c->tick;
    c->st.hits++;
    return c->slots[slot].tex;
}

uint32_t cu_gpu_cache_find_best(cu_gpu_cache *c, uint64_t hash, int view, int *level_out) {
    for (int l = 0; l < 8; l++) {
        int slot = km_find(&c->index, (cu_view_key){hash, view, l});
        if (slot >= 0) {
            c->slots[slot].tick = ++c->tick;
            c->st.hits++;
            if (level_out) *level_out = l;
            return c->slots[slot].tex;
        }
    }
    c->st.misses++;
    return 0;
}

/* Evict unpinned LRU entries (never `keep`) until `need` more bytes fit; false if they cannot. */
static bool gpu_make_room(cu_gpu_cache *c, uint64_t need, int keep) {
    while (c->st.bytes + need > c->desc.budget_bytes) {
        int best = -1;
        for (int i = 0; i < c->nslots; i++) {
            gpu_slot *s = &c->slots[i];
            if (!s->tex || i == keep || gpu_pinned(c, s)) continue;
            if (best < 0 || s->tick < c->slots[best].tick) best = i;
        }
        if (best < 0) return false;
        cu_view_key key = c->slots[best].key;
        uint64_t bytes = c->slots[best].bytes;
        km_del(&c->index, key);
        gpu_slot_release(c, &c->slots[best]);
        c->st.evictions++;
        if (c->desc.evicted) c->desc.evicted(c->desc.user, key, bytes);
        else
            CU_EVENT("texture-evicted", CU_EVF_HASH("hash", key.hash), CU_EVF_INT("view", key.view),
                     CU_EVF_INT("level", key.level), CU_EVF_INT("bytes", bytes));
    }
    return true;
}

uint32_t cu_gpu_cache_upload(cu_gpu_cache *c, cu_view_key key, const cu_image *img) {
    if (!img || img->width <= 0 || img->height <= 0) return 0;
    uint64_t bytes = c->desc.bytes ? c->desc.bytes(c->desc.user, img)
                                   : (uint64_t)img->width * (uint64_t)img->height * (uint64_t)c->desc.bytes_per_texel;
    bool pinned = km_find(&c->pins, key) >= 0;
    int old = km_find(&c->index, key);
    uint64_t freed_by_swap = old >= 0 ? c->slots[old].bytes : 0;
    /* Room for the new texture, counting the one it replaces as gone. */
    uint64_t need = bytes > freed_by_swap ? bytes - freed_by_swap : 0;
    if (!pinned) {
        /* Would it fit once every unpinned entry (but the one it replaces) were gone? */
        uint64_t evictable = 0;
        for (int i = 0; i < c->nslots; i++)
            if (c->slots[i].tex && i != old && !gpu_pinned(c, &c->slots[i])) evictable += c->slots[i].bytes;
        if (c->st.bytes - evictable + need > c->desc.budget_bytes) {
            c->st.refused++;
            return 0;
        }
    }
    uint32_t tex = c->desc.upload(c->desc.user, img);
    if (!tex) {
        c->st.failed++; /* nothing was evicted for it */
        return 0;
    }
    gpu_make_room(c, need, old);
    if (old >= 0) {
        /* Swap behind the same key: the old texture goes only once the new one is up. */
        gpu_slot *s = &c->slots[old];
        bool was_pinned = gpu_pinned(c, s);
        c->desc.release(c->desc.user, s->tex);
        c->st.bytes = c->st.bytes - s->bytes + bytes;
        if (was_pinned) c->st.pinned_bytes = c->st.pinned_bytes - s->bytes + bytes;
        s->bytes = bytes;
        s->tex = tex;
        s->first = 0;
        s->tick = ++c->tick;
        c->st.swaps++;
        c->st.uploads++;
        CU_EVENT(CU_EV_TEXTURE_SWAPPED, CU_EVF_HASH("hash", key.hash), CU_EVF_INT("view", key.view),
                 CU_EVF_INT("level", key.level));
    } else {
        int slot = -1;
        for (int i = 0; i < c->nslots; i++)
            if (!c->slots[i].tex) {
                slot = i;
                break;
            }
        if (slot < 0) {
            gpu_slot *ns = realloc(c->slots, (size_t)(c->nslots + 1) * sizeof *ns);
            if (!ns) {
                c->desc.release(c->desc.user, tex);
                c->st.failed++;
                return 0;
            }
            c->slots = ns;
            slot = c->nslots++;
        }
        if (!km_set(&c->index, key, slot)) {
            c->desc.release(c->desc.user, tex);
            c->st.failed++;
            return 0;
        }
        gpu_slot *s = &c->slots[slot];
        *s = (gpu_slot){key, tex, bytes, ++c->tick, 0, 0};
        c->st.bytes += bytes;
        c->st.count++;
        c->st.uploads++;
        if (pinned) {
            s->pin_frame = c->frame;
            c->st.pinned++;
            c->st.pinned_bytes += bytes;
        }
    }
    if (c->st.bytes > c->desc.budget_bytes) c->st.over_budget++;
    return tex;
}

bool cu_gpu_cache_evict(cu_gpu_cache *c, cu_view_key key) {
    int slot = km_find(&c->index, key);
    if (slot < 0) return false;
    km_del(&c->index, key);
    gpu_slot_release(c, &c->slots[slot]);
    return true;
}

int cu_gpu_cache_evict_hash(cu_gpu_cache *c, uint64_t hash) {
    int n = 0;
    for (int i = 0; i < c->nslots; i++) {
        gpu_slot *s = &c->slots[i];
        if (s->tex && s->key.hash == hash) {
            km_del(&c->index, s->key);
            gpu_slot_release(c, s);
            n++;
        }
    }
    return n;
}

cu_gpu_cache_stats cu_gpu_cache_query_stats(cu_gpu_cache *c) { return c->st; }

uint32_t cu_gpu_cache_trim(cu_gpu_cache *c, cu_view_key key, int first) {
    int slot = km_find(&c->index, key);
    if (slot < 0) return 0;
    gpu_slot *s = &c->slots[slot];
    if (first < 0 || first == s->first || !c->desc.remake) return s->tex;
    bool pinned = gpu_pinned(c, s);
    uint64_t bytes = 0;
    if (first < s->first && !pinned) {
        /* bringing levels back to an unpinned entry: only with room (the remake tells the size,
         * so it is made first and dropped when it does not fit) */
        uint32_t tex = c->desc.remake(c->desc.user, s->tex, first, &bytes);
        if (!tex) return s->tex;
        uint64_t need = bytes > s->bytes ? bytes - s->bytes : 0, evictable = 0;
        for (int i = 0; i < c->nslots; i++)
            if (c->slots[i].tex && i != slot && !gpu_pinned(c, &c->slots[i])) evictable += c->slots[i].bytes;
        if (c->st.bytes - evictable + need > c->desc.budget_bytes) {
            c->desc.release(c->desc.user, tex);
            c->st.refused++;
            return s->tex;
        }
        gpu_make_room(c, need, slot);
        s = &c->slots[slot];
        c->desc.release(c->desc.user, s->tex);
        c->st.bytes = c->st.bytes - s->bytes + bytes;
        s->tex = tex;
    } else {
        uint32_t tex = c->desc.remake(c->desc.user, s->tex, first, &bytes);
        if (!tex) return s->tex;
        uint64_t need = bytes > s->bytes ? bytes - s->bytes : 0;
        if (need) gpu_make_room(c, need, slot); /* pinned: what cannot go stays (over budget) */
        s = &c->slots[slot];
        c->desc.release(c->desc.user, s->tex);
        c->st.bytes = c->st.bytes - s->bytes + bytes;
        if (pinned) c->st.pinned_bytes = c->st.pinned_bytes - s->bytes + bytes;
        s->tex = tex;
    }
    if (first > s->first) c->st.trims++;
    else c->st.grows++;
    s->bytes = bytes;
    s->first = first;
    s->tick = ++c->tick;
    if (c->st.bytes > c->desc.budget_bytes) c->st.over_budget++;
    return s->tex;
}

int cu_gpu_cache_first(cu_gpu_cache *c, cu_view_key key) {
    int slot = km_find(&c->index, key);
    return slot < 0 ? -1 : c->slots[slot].first;
}

uint64_t cu_gpu_cache_bytes(cu_gpu_cache *c, cu_view_key key) {
    int slot = km_find(&c->index, key);
    return slot < 0 ? 0 : c->slots[slot].bytes;
}
