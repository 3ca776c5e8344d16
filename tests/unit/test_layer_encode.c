/* test_layer_encode.c — compact layers encoded on the job workers, uploaded on the main thread
 * (cu_clouds_gpu.layer_prepare / layer_make_prepared, docs/sky_scale.md §1). GL-free: the GPU is
 * a fake whose "textures" are the encoded blocks; threaded (ctest label tsan).
 *
 * - every ring and under layer of a bake is encoded on a worker (never on the main thread), and
 *   the main thread only makes the texture of what the worker encoded;
 * - the encoded blocks are the same bytes with 1 and 2 worker threads, and the same as encoding
 *   the delivered image on the main thread (core/texenc.h cu_texenc_encode).
 */
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/cloud_runtime.h"
#include "core/texenc.h"
#include "jobs/jobs.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]}, \"shadows\": \"off\","
    " \"bake\": {\"views\": 8, \"resolution\": 48, \"voxels\": 24, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [200, 1500, -100], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

enum { MAX_TEX = 64 };

typedef struct fake {
    pthread_t main;
    uint64_t hash[MAX_TEX + 1]; /* FNV-1a of texture id's blocks */
    uint32_t next;
    int made_main, made_prepared, prepared_on_main; /* main-thread counters */
    int prepared;                                   /* atomic: layer_prepare calls */
} fake;

static uint64_t fnv(const unsigned char *p, size_t n) {
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

static uint64_t enc_hash(const cu_texenc *e) {
    uint64_t h = fnv(e->data, e->bytes);
    return h ^ fnv((const unsigned char *)e->decode, sizeof e->decode);
}

static void *f_prepare(void *user, const cu_image *img) {
    fake *f = user;
    if (pthread_equal(pthread_self(), f->main)) __atomic_fetch_add(&f->prepared_on_main, 1, __ATOMIC_RELAXED);
    __atomic_fetch_add(&f->prepared, 1, __ATOMIC_RELAXED);
    cu_texenc *e = malloc(sizeof *e);
    cu_error err = {0};
    if (!e || cu_texenc_encode(img, CU_TEXENC_LA_RGTC, e, &err)) {
        free(e);
        return NULL;
    }
    return e;
}

static void f_prepared_free(void *user, void *p) {
    (void)user;
    cu_texenc_free(p);
    free(p);
}

static uint32_t f_make_prepared(void *user, const cu_image *img, void *p) {
    fake *f = user;
    (void)img;
    CHECK(pthread_equal(pthread_self(), f->main));
    if (!p || f->next >= MAX_TEX) {
        if (p) f_prepared_free(f, p);
        return 0;
    }
    uint32_t id = ++f->next;
    f->hash[id] = enc_hash(p);
    f->made_prepared++;
    f_prepared_free(f, p);
    return id;
}

static uint32_t f_make(void *user, const cu_image *img) {
    fake *f = user;
    CHECK(pthread_equal(pthread_self(), f->main));
    cu_texenc e;
    cu_error err = {0};
    if (f->next >= MAX_TEX || cu_texenc_encode(img, CU_TEXENC_LA_RGTC, &e, &err)) return 0;
    uint32_t id = ++f->next;
    f->hash[id] = enc_hash(&e);
    f->made_main++;
    cu_texenc_free(&e);
    return id;
}

static void f_destroy(void *user, uint32_t id) { (void)user; (void)id; }

/* Bake the scene's cloud with `threads` workers; the hashes of its 9 layers (ring + under) as the
 * textures hold them, and of the delivered images encoded here. */
static bool bake(int threads, uint64_t got[9], uint64_t ref[9], fake *f) {
    memset(f, 0, sizeof *f);
    f->main = pthread_self();
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = threads})) {
        CHECK(0);
        return false;
    }
    cu_scene sc;
    cu_error err = {0};
    bool ok = cu_scene_load_memory(&sc, k_scene, strlen(k_scene), "test", &err) == 0;
    CHECK_MSG(ok, "scene: %s", err.msg);
    cu_world *w = ok ? cu_world_make(NULL) : NULL;
    cu_clouds_gpu gpu = {.layer_make = f_make, .destroy = f_destroy, .user = f, .layer_prepare = f_prepare,
                         .layer_make_prepared = f_make_prepared, .layer_prepared_free = f_prepared_free};
    cu_clouds *m = w ? cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc, .gpu = gpu, .keep_images = true}) : NULL;
    cu_entity e = m ? cu_clouds_spawn_one(m, 0, NULL) : (cu_entity){0};
    ok = e.id && cu_clouds_bake_all(m, w, 120);
    CHECK(ok);
    for (int k = 0; ok && k < 9; k++) {
        uint32_t id = cu_clouds_view_texture(m, e, k);
        const cu_image *img = cu_clouds_view_image(m, e, k);
        CHECK(id > 0 && id <= MAX_TEX && img);
        if (!(id > 0 && id <= MAX_TEX && img)) { ok = false; break; }
        got[k] = f->hash[id];
        cu_texenc te;
        CHECK(cu_texenc_encode(img, CU_TEXENC_LA_RGTC, &te, &err) == 0);
        ref[k] = enc_hash(&te);
        cu_texenc_free(&te);
    }
    if (m) cu_clouds_destroy(m);
    if (w) cu_world_destroy(w);
    cu_scene_free(&sc);
    cu_jobs_shutdown();
    return ok;
}

TEST(layer_encode, on_the_workers_same_bytes_1_and_2_threads) {
    uint64_t g1[9], r1[9], g2[9], r2[9];
    fake f1, f2;
    if (!bake(1, g1, r1, &f1) || !bake(2, g2, r2, &f2)) return;
    for (int k = 0; k < 9; k++) {
        CHECK_MSG(g1[k] == r1[k], "slot %d: worker-encoded blocks differ from the main thread's encoding", k);
        CHECK_MSG(g1[k] == g2[k], "slot %d: 1 and 2 threads encode different blocks", k);
        CHECK_MSG(g2[k] == r2[k], "slot %d (2 threads): worker-encoded blocks differ", k);
    }
    for (int i = 0; i < 2; i++) {
        const fake *f = i ? &f2 : &f1;
        CHECK_EQ_INT(f->made_main, 0);          /* nothing encoded on the main thread */
        CHECK(f->made_prepared >= 9);            /* every layer from a worker's encoding */
        CHECK_EQ_INT(f->prepared_on_main, 0);
        CHECK(f->prepared >= f->made_prepared);
    }
    printf("layer_encode: 9 layers encoded on the workers, the same blocks with 1 and 2 threads "
           "(%d and %d textures made from worker encodings)\n", f1.made_prepared, f2.made_prepared);
}
