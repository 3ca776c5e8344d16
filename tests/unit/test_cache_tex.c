/* test_cache_tex.c — the CPU cache of decoded views and the GPU residency policy
 * (engine/assets/texcache.h): LRU by bytes, acquire/release lifetimes, pinning that is never
 * evicted, swaps behind the same key, over-budget accounting; the CPU cache under threads (TSan). */
#include "tests/test.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "assets/disk_cache.h"
#include "assets/texcache.h"
#include "core/texenc.h"
#include "core/util.h"

static cu_image make_img(int w, int h, float v) {
    cu_image img;
    cu_image_alloc(&img, w, h);
    for (int i = 0; i < w * h * 4; i++) img.rgba[i] = v;
    return img;
}

static cu_view_key K(uint64_t h, int v, int l) { return (cu_view_key){h, v, l}; }

TEST(cpu_cache, lru_by_bytes) {
    /* 8×8 float RGBA = 1024 bytes each; room for 4. */
    cu_cpu_cache *c = cu_cpu_cache_make(&(cu_cpu_cache_desc){.max_bytes = 4096});
    for (int i = 0; i < 4; i++) {
        cu_image img = make_img(8, 8, (float)i);
        CHECK(cu_cpu_cache_put(c, K(1, i, 0), &img));
        CHECK(img.rgba == NULL); /* taken */
    }
    CHECK_EQ_INT(cu_cpu_cache_query_stats(c).bytes, 4096);
    /* Use view 0 so view 1 is the least recently used. */
    cu_cpu_view v0 = cu_cpu_cache_acquire(c, K(1, 0, 0));
    CHECK(v0.id != 0);
    cu_cpu_cache_release(c, v0);
    cu_image img = make_img(8, 8, 9);
    CHECK(cu_cpu_cache_put(c, K(1, 4, 0), &img));
    CHECK(cu_cpu_cache_contains(c, K(1, 0, 0)));
    CHECK(!cu_cpu_cache_contains(c, K(1, 1, 0)));
    CHECK(cu_cpu_cache_contains(c, K(1, 2, 0)));
    CHECK(cu_cpu_cache_contains(c, K(1, 4, 0)));
    CHECK_EQ_INT(cu_cpu_cache_query_stats(c).evictions, 1);
    CHECK(cu_cpu_cache_query_stats(c).bytes <= 4096);
    /* Level is part of the key. */
    CHECK(!cu_cpu_cache_contains(c, K(1, 0, 1)));
    cu_cpu_view miss = cu_cpu_cache_acquire(c, K(2, 0, 0));
    CHECK(miss.id == 0);
    CHECK(cu_cpu_cache_image(c, miss) == NULL);
    cu_cpu_cache_destroy(c);
}

TEST(cpu_cache, acquired_images_survive_eviction_and_replacement) {
    cu_cpu_cache *c = cu_cpu_cache_make(&(cu_cpu_cache_desc){.max_bytes = 2048});
    cu_image a = make_img(8, 8, 1), b = make_img(8, 8, 2);
    cu_cpu_cache_put(c, K(1, 0, 0), &a);
    cu_cpu_cache_put(c, K(1, 1, 0), &b);
    cu_cpu_view va = cu_cpu_cache_acquire(c, K(1, 0, 0));
    /* Two more puts: view 0 is acquired, so view 1 and the first new one go instead. */
    for (int i = 2; i < 4; i++) {
        cu_image x = make_img(8, 8, (float)i);
        cu_cpu_cache_put(c, K(1, i, 0), &x);
    }
    CHECK(cu_cpu_cache_contains(c, K(1, 0, 0)));
    const cu_image *ia = cu_cpu_cache_image(c, va);
    CHECK(ia && ia->rgba[0] == 1.0f);
    /* Replacing an acquired image: the holder keeps the old pixels until release. */
    cu_image a2 = make_img(8, 8, 5);
    cu_cpu_cache_put(c, K(1, 0, 0), &a2);
    ia = cu_cpu_cache_image(c, va);
    CHECK(ia && ia->rgba[0] == 1.0f);
    cu_cpu_view vb = cu_cpu_cache_acquire(c, K(1, 0, 0));
    const cu_image *ib = cu_cpu_cache_image(c, vb);
    CHECK(ib && ib->rgba[0] == 5.0f);
    cu_cpu_cache_release(c, va);
    CHECK(cu_cpu_cache_image(c, va) == NULL); /* stale handle */
    cu_cpu_cache_release(c, va);              /* double release is harmless */
    /* The detached old pixels still count, so the put evicted view 3: only the new view 0 is left. */
    CHECK(!cu_cpu_cache_contains(c, K(1, 3, 0)));
    CHECK_EQ_INT(cu_cpu_cache_query_stats(c).bytes, 1024); /* the old pixels went with va's release */
    CHECK_EQ_INT(cu_cpu_cache_invalidate(c, 1), 1);
    CHECK(cu_cpu_cache_image(c, vb) != NULL); /* still held */
    cu_cpu_cache_release(c, vb);
    CHECK_EQ_INT(cu_cpu_cache_query_stats(c).count, 0);
    CHECK_EQ_INT(cu_cpu_cache_query_stats(c).bytes, 0);
    cu_cpu_cache_destroy(c);
}

typedef struct thr_arg {
    cu_cpu_cache *c;
    int id;
    int bad;
} thr_arg;

static void *cpu_worker(void *p) {
    thr_arg *a = p;
    uint32_t s = (uint32_t)a->id * 7919u + 1;
    for (int i = 0; i < 3000; i++) {
        s = s * 1664525u + 1013904223u;
        int view = (int)((s >> 8) % 24);
        if ((s >> 20) % 3 == 0) {
            cu_image img = make_img(4, 4, (float)view);
            cu_cpu_cache_put(a->c, K(9, view, 0), &img);
        } else {
            cu_cpu_view v = cu_cpu_cache_acquire(a->c, K(9, view, 0));
            const cu_image *img = cu_cpu_cache_image(a->c, v);
            if (v.id && (!img || img->rgba[0] != (float)view || img->rgba[63] != (float)view)) a->bad++;
            cu_cpu_cache_release(a->c, v);
        }
        if (i % 500 == 0) cu_cpu_cache_invalidate(a->c, 9);
    }
    return NULL;
}

TEST(cpu_cache, threads) {
    /* 4×4 images = 256 bytes; room for 8 of 24 keys, so evictions run all the time. */
    cu_cpu_cache *c = cu_cpu_cache_make(&(cu_cpu_cache_desc){.max_bytes = 2048});
    pthread_t t[4];
    thr_arg a[4];
    for (int i = 0; i < 4; i++) {
        a[i] = (thr_arg){c, i, 0};
        pthread_create(&t[i], NULL, cpu_worker, &a[i]);
    }
    int bad = 0;
    for (int i = 0; i < 4; i++) {
        pthread_join(t[i], NULL);
        bad += a[i].bad;
    }
    CHECK_EQ_INT(bad, 0);
    cu_cpu_cache_stats s = cu_cpu_cache_query_stats(c);
    CHECK_EQ_INT(s.acquired, 0);
    CHECK(s.bytes <= 2048);
    CHECK(s.evictions > 0);
    cu_cpu_cache_destroy(c);
}

/* A fake renderer: counts live textures and their bytes. */
typedef struct fake_gpu {
    uint32_t next;
    int live;
    int uploads, releases;
    bool fail_next;
} fake_gpu;

static uint32_t fake_upload(void *user, const cu_image *img) {
    fake_gpu *g = user;
    (void)img;
    if (g->fail_next) {
        g->fail_next = false;
        return 0;
    }
    g->live++;
    g->uploads++;
    return ++g->next;
}

static void fake_release(void *user, uint32_t tex) {
    fake_gpu *g = user;
    CHECK(tex != 0);
    g->live--;
    g->releases++;
}

TEST(gpu_cache, lru_and_pinning) {
    fake_gpu g = {0};
    /* 16×16 RGBA8 = 1024 bytes; budget 4 textures. */
    cu_gpu_cache *c = cu_gpu_cache_make(&(cu_gpu_cache_desc){
        .budget_bytes = 4096, .upload = fake_upload, .release = fake_release, .user = &g});
    CHECK(c != NULL);
    cu_image img = make_img(16, 16, 0.5f);
    const uint64_t h = 77;
    int n = 8;
    /* Frame 1: the blend needs view 0 and its neighbours (7, 1) + the under view. */
    cu_gpu_cache_begin_frame(c);
    cu_gpu_cache_pin_ring(c, h, 0, n, 0, 1);
    CHECK(cu_gpu_cache_is_pinned(c, K(h, 7, 0)) && cu_gpu_cache_is_pinned(c, K(h, 1, 0)));
    CHECK(cu_gpu_cache_is_pinned(c, K(h, CU_VIEW_UNDER, 0)));
    CHECK(!cu_gpu_cache_is_pinned(c, K(h, 2, 0)));
    int order[] = {0, 1, 7, CU_VIEW_UNDER};
    for (int i = 0; i < 4; i++) CHECK(cu_gpu_cache_upload(c, K(h, order[i], 0), &img) != 0);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).pinned, 4);
    /* Full; an unpinned prefetch of view 2 is refused, nothing pinned goes. */
    CHECK(cu_gpu_cache_upload(c, K(h, 2, 0), &img) == 0);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).refused, 1);
    for (int i = 0; i < 4; i++) CHECK(cu_gpu_cache_find(c, K(h, order[i], 0)) != 0);
    /* Frame 2: the camera moved to view 1: pins 0, 1, 2 + under; view 7 is evictable. */
    cu_gpu_cache_begin_frame(c);
    cu_gpu_cache_pin_ring(c, h, 0, n, 1, 1);
    uint32_t t2 = cu_gpu_cache_upload(c, K(h, 2, 0), &img);
    CHECK(t2 != 0);
    CHECK(cu_gpu_cache_find(c, K(h, 7, 0)) == 0);
    CHECK(cu_gpu_cache_find(c, K(h, 0, 0)) != 0);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).evictions, 1);
    CHECK_EQ_INT(g.live, 4);
    /* Frame 3: nothing pinned; LRU order decides: touch 2 and under, then two uploads evict 0 and 1. */
    cu_gpu_cache_begin_frame(c);
    cu_gpu_cache_find(c, K(h, 2, 0));
    cu_gpu_cache_find(c, K(h, CU_VIEW_UNDER, 0));
    CHECK(cu_gpu_cache_upload(c, K(h, 3, 0), &img) != 0);
    CHECK(cu_gpu_cache_upload(c, K(h, 4, 0), &img) != 0);
    CHECK(cu_gpu_cache_find(c, K(h, 0, 0)) == 0);
    CHECK(cu_gpu_cache_find(c, K(h, 1, 0)) == 0);
    CHECK(cu_gpu_cache_find(c, K(h, 2, 0)) != 0);
    CHECK(cu_gpu_cache_find(c, K(h, CU_VIEW_UNDER, 0)) != 0);
    cu_gpu_cache_stats s = cu_gpu_cache_query_stats(c);
    CHECK(s.bytes <= s.budget_bytes);
    CHECK_EQ_INT(s.count, 4);
    CHECK_EQ_INT(g.live, 4);
    cu_gpu_cache_destroy(c);
    CHECK_EQ_INT(g.live, 0);
    CHECK_EQ_INT(g.uploads, g.releases);
    cu_image_free(&img);
}

/* The evicted hook is told of budget evictions only (not of a swap, a single-key evict or an
 * evict_hash the caller asked for); cu_gpu_cache_evict releases one key. */
typedef struct evict_log { cu_view_key keys[16]; uint64_t bytes[16]; int n; } evict_log;
static evict_log g_evlog;
static void on_evicted(void *user, cu_view_key key, uint64_t bytes) {
    (void)user;
    if (g_evlog.n < 16) g_evlog.keys[g_evlog.n] = key, g_evlog.bytes[g_evlog.n] = bytes;
    g_evlog.n++;
}
static uint32_t hook_upload(void *user, const cu_image *img) { return fake_upload(((void **)user)[0], img); }
static void hook_release(void *user, uint32_t tex) { fake_release(((void **)user)[0], tex); }

/* Compact layers (docs/sky_scale.md §1): the budget counts what the bytes callback says a
 * texture holds (a 256² la-rgtc layer with its mips: 87 424 bytes), so 3 fit in 3 such layers'
 * bytes and a 4th evicts; at w·h·11 (the RGBA16F estimate) one would not fit. */
static uint64_t compact_bytes(void *user, const cu_image *img) {
    (void)user;
    return cu_texenc_bytes(CU_TEXENC_LA_RGTC, img->width, img->height, 0);
}

TEST(gpu_cache, budget_counts_compact_bytes_exactly) {
    fake_gpu g = {0};
    const uint64_t layer = 16 * (4096 + 1024 + 256 + 64 + 16 + 4 + 1 + 1 + 1);
    CHECK_EQ_INT(compact_bytes(NULL, &(cu_image){256, 256, NULL}), layer);
    cu_gpu_cache *c = cu_gpu_cache_make(&(cu_gpu_cache_desc){
        .budget_bytes = 3 * layer, .upload = fake_upload, .release = fake_release, .user = &g, .bytes = compact_bytes});
    cu_image img = make_img(256, 256, 0.25f);
    for (int v = 0; v < 3; v++) CHECK(cu_gpu_cache_upload(c, K(5, v, 0), &img) != 0);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).bytes, 3 * layer);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).evictions, 0);
    CHECK(cu_gpu_cache_upload(c, K(5, 3, 0), &img) != 0); /* the least recently used goes */
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).evictions, 1);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).bytes, 3 * layer);
    CHECK_EQ_INT(g.live, 3);
    cu_gpu_cache_destroy(c);
    cu_image_free(&img);
    fake_gpu g2 = {0};
    cu_gpu_cache *c2 = cu_gpu_cache_make(&(cu_gpu_cache_desc){
        .budget_bytes = 3 * layer, .bytes_per_texel = 11, .upload = fake_upload, .release = fake_release, .user = &g2});
    cu_image one = make_img(256, 256, 0.25f);
    CHECK(cu_gpu_cache_upload(c2, K(5, 0, 0), &one) == 0); /* 720 896 bytes: over the budget, refused */
    cu_gpu_cache_destroy(c2);
    cu_image_free(&one);
}

/* Mip trimming (docs/sky_scale.md §2): a remake of a 256² la-rgtc layer keeping levels first..;
 * the bytes counted are exactly those levels', a trim always fits, bringing levels back to an
 * unpinned entry needs room (refused otherwise: the trimmed texture stays), to a pinned one it
 * goes through over the budget. */
static uint32_t fake_remake(void *user, uint32_t tex, int first, uint64_t *bytes) {
    (void)tex;
    fake_gpu *g = user;
    *bytes = cu_texenc_bytes(CU_TEXENC_LA_RGTC, 256, 256, first);
    g->live++;
    return ++g->next;
}

TEST(gpu_cache, trim_counts_the_levels_kept) {
    fake_gpu g = {0};
    const uint64_t full = cu_texenc_bytes(CU_TEXENC_LA_RGTC, 256, 256, 0);
    const uint64_t from2 = cu_texenc_bytes(CU_TEXENC_LA_RGTC, 256, 256, 2);
    CHECK_EQ_INT(from2, 16 * (256 + 64 + 16 + 4 + 1 + 1 + 1)); /* 64², 32², ... 1×1 in 4×4 blocks */
    cu_gpu_cache *c = cu_gpu_cache_make(&(cu_gpu_cache_desc){.budget_bytes = 2 * full, .upload = fake_upload,
        .release = fake_release, .user = &g, .bytes = compact_bytes, .remake = fake_remake});
    cu_image img = make_img(256, 256, 0.25f);
    uint32_t t0 = cu_gpu_cache_upload(c, K(5, 0, 0), &img);
    CHECK(t0 != 0 && cu_gpu_cache_upload(c, K(5, 1, 0), &img) != 0);
    CHECK_EQ_INT(cu_gpu_cache_first(c, K(5, 0, 0)), 0);
    CHECK_EQ_INT(cu_gpu_cache_first(c, K(5, 9, 0)), -1);
    uint32_t t1 = cu_gpu_cache_trim(c, K(5, 0, 0), 2);
    CHECK(t1 != 0 && t1 != t0);
    CHECK_EQ_INT(cu_gpu_cache_find(c, K(5, 0, 0)), t1);
    CHECK_EQ_INT(cu_gpu_cache_first(c, K(5, 0, 0)), 2);
    CHECK_EQ_INT(cu_gpu_cache_bytes(c, K(5, 0, 0)), from2);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).bytes, full + from2);
    CHECK_EQ_INT(g.live, 2); /* the old texture was released */
    CHECK_EQ_INT(cu_gpu_cache_trim(c, K(5, 0, 0), 2), t1); /* nothing to do */
    /* a third full layer fits next to the trimmed one only after evicting: fill the budget */
    CHECK(cu_gpu_cache_upload(c, K(5, 2, 0), &(cu_image){64, 64, img.rgba}) != 0);
    uint64_t before = cu_gpu_cache_query_stats(c).bytes;
    /* unpinned, no room without evicting: K(5,1) and K(5,2) are older, so they go */
    uint32_t t2 = cu_gpu_cache_trim(c, K(5, 0, 0), 0);
    CHECK(t2 != 0 && t2 != t1);
    CHECK_EQ_INT(cu_gpu_cache_first(c, K(5, 0, 0)), 0);
    CHECK(cu_gpu_cache_query_stats(c).bytes <= 2 * full);
    CHECK(cu_gpu_cache_query_stats(c).evictions >= 1);
    CHECK(before > 0);
    /* pinned: levels come back even over the budget */
    cu_gpu_cache_trim(c, K(5, 0, 0), 3);
    cu_gpu_cache_begin_frame(c);
    cu_gpu_cache_pin(c, K(5, 0, 0));
    for (int v = 1; v < 3; v++) {
        cu_gpu_cache_pin(c, K(5, v, 0));
        cu_gpu_cache_upload(c, K(5, v, 0), &img);
    }
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).bytes, 2 * full + cu_texenc_bytes(CU_TEXENC_LA_RGTC, 256, 256, 3));
    cu_gpu_cache_trim(c, K(5, 0, 0), 0);
    CHECK_EQ_INT(cu_gpu_cache_first(c, K(5, 0, 0)), 0);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).bytes, 3 * full);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).pinned_bytes, 3 * full);
    CHECK(cu_gpu_cache_query_stats(c).over_budget >= 1);
    /* unpinned and nothing evictable: refused, the trimmed texture stays */
    cu_gpu_cache_begin_frame(c);
    cu_gpu_cache_pin(c, K(5, 1, 0));
    cu_gpu_cache_pin(c, K(5, 2, 0));
    uint32_t t3 = cu_gpu_cache_trim(c, K(5, 0, 0), 4);
    uint64_t refused = cu_gpu_cache_query_stats(c).refused;
    CHECK_EQ_INT(cu_gpu_cache_trim(c, K(5, 0, 0), 0), t3);
    CHECK_EQ_INT(cu_gpu_cache_first(c, K(5, 0, 0)), 4);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).refused, refused + 1);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).trims, 3);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).grows, 2);
    cu_gpu_cache_destroy(c);
    CHECK_EQ_INT(g.live, 0);
    cu_image_free(&img);
}

TEST(gpu_cache, evicted_hook_and_single_evict) {
    fake_gpu g = {0};
    void *user[1] = {&g};
    memset(&g_evlog, 0, sizeof g_evlog);
    cu_gpu_cache *c = cu_gpu_cache_make(&(cu_gpu_cache_desc){.budget_bytes = 3072, .upload = hook_upload,
                                                             .release = hook_release, .evicted = on_evicted, .user = user});
    cu_image img = make_img(16, 16, 0.5f); /* 1024 bytes */
    const uint64_t h = 5;
    cu_gpu_cache_begin_frame(c);
    for (int v = 0; v < 3; v++) CHECK(cu_gpu_cache_upload(c, K(h, v, 0), &img) != 0);
    CHECK(cu_gpu_cache_upload(c, K(h, 0, 0), &img) != 0); /* a swap: no eviction */
    CHECK_EQ_INT(g_evlog.n, 0);
    cu_gpu_cache_find(c, K(h, 0, 0)); /* 1 is now least recently used */
    CHECK(cu_gpu_cache_upload(c, K(h, 3, 0), &img) != 0);
    CHECK_EQ_INT(g_evlog.n, 1);
    CHECK(g_evlog.keys[0].hash == h && g_evlog.keys[0].view == 1 && g_evlog.keys[0].level == 0);
    CHECK(g_evlog.bytes[0] == 1024);
    CHECK(cu_gpu_cache_evict(c, K(h, 2, 0)));
    CHECK(!cu_gpu_cache_evict(c, K(h, 2, 0)));
    CHECK(cu_gpu_cache_find(c, K(h, 2, 0)) == 0);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).count, 2);
    CHECK(cu_gpu_cache_query_stats(c).bytes == 2048);
    CHECK_EQ_INT(cu_gpu_cache_evict_hash(c, h), 2);
    CHECK_EQ_INT(g_evlog.n, 1);
    CHECK_EQ_INT((int)cu_gpu_cache_query_stats(c).evictions, 1);
    CHECK_EQ_INT(g.live, 0);
    cu_gpu_cache_destroy(c);
    cu_image_free(&img);
}

TEST(gpu_cache, pinned_go_over_budget_and_swaps) {
    fake_gpu g = {0};
    cu_gpu_cache *c = cu_gpu_cache_make(&(cu_gpu_cache_desc){
        .budget_bytes = 2048, .upload = fake_upload, .release = fake_release, .user = &g});
    cu_image img = make_img(16, 16, 0.5f);
    cu_gpu_cache_begin_frame(c);
    for (int v = 0; v < 3; v++) cu_gpu_cache_pin(c, K(5, v, 0));
    for (int v = 0; v < 3; v++) CHECK(cu_gpu_cache_upload(c, K(5, v, 0), &img) != 0);
    cu_gpu_cache_stats s = cu_gpu_cache_query_stats(c);
    CHECK_EQ_INT(s.bytes, 3072);
    CHECK(s.over_budget >= 1);
    CHECK_EQ_INT(s.pinned_bytes, 3072);
    /* Next frame without pins: the next upload brings it back under the budget. */
    cu_gpu_cache_begin_frame(c);
    CHECK(cu_gpu_cache_upload(c, K(5, 9, 0), &img) != 0);
    CHECK(cu_gpu_cache_query_stats(c).bytes <= 2048);
    /* A swap behind the same key: new texture id, old one released, bytes unchanged. */
    uint32_t before = cu_gpu_cache_find(c, K(5, 9, 0));
    int live = g.live;
    uint32_t after = cu_gpu_cache_upload(c, K(5, 9, 0), &img);
    CHECK(after != 0 && after != before);
    CHECK_EQ_INT(g.live, live);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).swaps, 1);
    CHECK(cu_gpu_cache_find(c, K(5, 9, 0)) == after);
    /* Progressive: a preview stands in until the full level arrives. */
    int level = -1;
    CHECK(cu_gpu_cache_upload(c, K(6, 0, 1), &img) != 0);
    CHECK(cu_gpu_cache_find_best(c, 6, 0, &level) != 0);
    CHECK_EQ_INT(level, 1);
    CHECK(cu_gpu_cache_upload(c, K(6, 0, 0), &img) != 0);
    CHECK(cu_gpu_cache_find_best(c, 6, 0, &level) != 0);
    CHECK_EQ_INT(level, 0);
    /* A failed upload changes nothing. */
    g.fail_next = true;
    CHECK(cu_gpu_cache_upload(c, K(7, 0, 0), &img) == 0);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).failed, 1);
    CHECK_EQ_INT(cu_gpu_cache_evict_hash(c, 6), 2);
    CHECK(cu_gpu_cache_find_best(c, 6, 0, NULL) == 0);
    cu_gpu_cache_destroy(c);
    CHECK_EQ_INT(g.live, 0);
    cu_image_free(&img);
}

TEST(cpu_cache, load_png_from_disk_cache) {
    char dir[1024], png[1100];
    snprintf(dir, sizeof dir, "%s/texload", cu_test_tmpdir());
    snprintf(png, sizeof png, "%s/src.png", cu_test_tmpdir());
    cu_image img = make_img(16, 8, 0.25f);
    cu_error err;
    CHECK_EQ_INT(cu_image_write_png(&img, png, &err), 0);
    cu_image_free(&img);
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    CHECK(dc != NULL);
    if (!dc) return;
    CHECK_EQ_INT(cu_disk_cache_put(dc, 3, 0, (cu_cache_file[]){{.name = "view_0.png", .path = png}}, 1, &err), 0);
    cu_cache_entry e;
    CHECK_EQ_INT(cu_disk_cache_get(dc, 3, 0, &e), CU_CACHE_HIT);
    cu_cpu_cache *c = cu_cpu_cache_make(NULL);
    CHECK_EQ_INT(cu_cpu_cache_load_png(c, K(3, 0, 0), &e, "view_0.png", &err), 0);
    CHECK_EQ_INT(cu_cpu_cache_load_png(c, K(3, 1, 0), &e, "view_1.png", &err), 2);
    cu_cpu_view v = cu_cpu_cache_acquire(c, K(3, 0, 0));
    const cu_image *got = cu_cpu_cache_image(c, v);
    CHECK(got && got->width == 16 && got->height == 8);
    if (got) CHECK_NEAR(got->rgba[3], 0.25, 0.01); /* alpha survives the PNG round trip */
    cu_cpu_cache_release(c, v);
    cu_cpu_cache_destroy(c);
    cu_cache_entry_free(&e);
    cu_disk_cache_close(dc);
}

TEST(gpu_cache, random_ops_match_a_model) {
    /* Random uploads, finds, hash evictions and frames against a plain array model of what must be
     * resident (budget large enough that only evict_hash removes): exercises the key index. */
    fake_gpu g = {0};
    cu_gpu_cache *c = cu_gpu_cache_make(&(cu_gpu_cache_desc){
        .budget_bytes = (uint64_t)1 << 40, .upload = fake_upload, .release = fake_release, .user = &g});
    cu_image img = make_img(2, 2, 1);
    enum { H = 7, V = 40, L = 2 };
    static uint32_t model[H][V][L];
    memset(model, 0, sizeof model);
    uint32_t s = 1;
    for (int i = 0; i < 20000; i++) {
        s = s * 1664525u + 1013904223u;
        int h = (int)((s >> 8) % H), v = (int)((s >> 12) % V) - 2, l = (int)((s >> 20) % L);
        int op = (int)((s >> 24) % 16);
        if (op < 7) {
            uint32_t t = cu_gpu_cache_upload(c, K((uint64_t)h, v, l), &img);
            CHECK(t != 0);
            model[h][v + 2][l] = t;
        } else if (op < 15) {
            CHECK_EQ_INT(cu_gpu_cache_find(c, K((uint64_t)h, v, l)), model[h][v + 2][l]);
        } else if ((s & 7) == 0) {
            int n = 0;
            for (int a = 0; a < V; a++)
                for (int b = 0; b < L; b++) {
                    if (model[h][a][b]) n++;
                    model[h][a][b] = 0;
                }
            CHECK_EQ_INT(cu_gpu_cache_evict_hash(c, (uint64_t)h), n);
        } else {
            cu_gpu_cache_begin_frame(c);
        }
    }
    int live = 0;
    for (int h = 0; h < H; h++)
        for (int a = 0; a < V; a++)
            for (int b = 0; b < L; b++) live += model[h][a][b] != 0;
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).count, live);
    CHECK_EQ_INT(g.live, live);
    cu_gpu_cache_destroy(c);
    cu_image_free(&img);
}

TEST(gpu_cache, frame_cost_50_clouds) {
    /* 50 clouds × (32 ring + under) × 2 levels resident; per frame: begin, pin the front ±1 and
     * under of every cloud, find the 4 textures the blend draws. Prints the cost per frame. */
    fake_gpu g = {0};
    cu_gpu_cache *c = cu_gpu_cache_make(&(cu_gpu_cache_desc){
        .budget_bytes = (uint64_t)1 << 40, .upload = fake_upload, .release = fake_release, .user = &g});
    cu_image img = make_img(2, 2, 1);
    for (int cl = 0; cl < 50; cl++)
        for (int v = -1; v < 32; v++)
            for (int l = 0; l < 2; l++) cu_gpu_cache_upload(c, K(1000 + (uint64_t)cl, v, l), &img);
    const int frames = 2000;
    double t0 = cu_wall_seconds();
    int found = 0;
    for (int f = 0; f < frames; f++) {
        cu_gpu_cache_begin_frame(c);
        for (int cl = 0; cl < 50; cl++) {
            int front = (f / 10 + cl) % 32;
            cu_gpu_cache_pin_ring(c, 1000 + (uint64_t)cl, 0, 32, front, 1);
            for (int k = -1; k <= 1; k++) found += cu_gpu_cache_find(c, K(1000 + (uint64_t)cl, (front + k + 32) % 32, 0)) != 0;
            found += cu_gpu_cache_find(c, K(1000 + (uint64_t)cl, CU_VIEW_UNDER, 0)) != 0;
        }
    }
    double us = (cu_wall_seconds() - t0) / frames * 1e6;
    CHECK_EQ_INT(found, frames * 50 * 4);
    CHECK_EQ_INT(cu_gpu_cache_query_stats(c).pinned, 200);
    printf("gpu_cache_frame_cost: 3300 resident, 50 clouds × 4 pins + 4 finds: %.1f us per frame\n", us);
    CHECK(us < 2000); /* a small fraction of a 16 ms frame */
    cu_gpu_cache_destroy(c);
    cu_image_free(&img);
}
