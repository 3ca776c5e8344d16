/* test_layer_encode.c — compact layers encoded on the job workers, uploaded on the main thread
 * (cu_clouds_gpu.layer_prepare / layer_make_prepared, docs/sky_scale.md §1). GL-free: the GPU is
 * a fake whose "textures" are the encoded blocks; threaded (ctest label tsan).
 *
 * - every ring and under layer of a bake is encoded on a worker (never on the main thread), and
 *   the main thread only makes the texture of what the worker encoded;
 * - the encoded blocks are the same bytes with 1 and 2 worker threads, and the same as encoding
 *   the delivered image on the main thread (core/texenc.h cu_texenc_encode);
 * - a bake folder (manifest.json + PNGs of cu_bake_scene) loaded with cu_clouds_load_manifest is
 *   decoded and encoded on the workers too (docs/sky_scale.md §3): the same blocks with 1 and 2
 *   threads and as the former load on the main thread (cu_clouds_desc.load_on_main), each slot's
 *   image within the 8-bit files' rounding of the freshly baked view of that slot;
 * - cu_clouds_load_manifest_async returns before any view is stored, bakes nothing while the files
 *   load, stores the same blocks as the synchronous load, and a file that cannot be read is baked.
 */
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/cloud_runtime.h"
#include "cloud_bake/bake.h"
#include "core/image.h"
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

static bool img_dup(cu_image *dst, const cu_image *src) {
    if (cu_image_alloc(dst, src->width, src->height)) return false;
    memcpy(dst->rgba, src->rgba, (size_t)src->width * (size_t)src->height * 4 * sizeof(float));
    return true;
}

/* What each case opens: the jobs with `threads` workers, the test scene, a world, and the fake GPU
 * on f (zeroed, its main thread this one). */
typedef struct enc_env {
    cu_scene sc;
    bool scene;
    cu_world *w;
    cu_clouds_gpu gpu;
} enc_env;

static bool env_open(enc_env *v, int threads, fake *f) {
    memset(v, 0, sizeof *v);
    memset(f, 0, sizeof *f);
    f->main = pthread_self();
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = threads})) {
        CHECK(0);
        return false;
    }
    cu_error err = {0};
    v->scene = cu_scene_load_memory(&v->sc, k_scene, strlen(k_scene), "test", &err) == 0;
    CHECK_MSG(v->scene, "scene: %s", err.msg);
    v->w = v->scene ? cu_world_make(NULL) : NULL;
    v->gpu = (cu_clouds_gpu){.layer_make = f_make, .destroy = f_destroy, .user = f, .layer_prepare = f_prepare,
                             .layer_make_prepared = f_make_prepared, .layer_prepared_free = f_prepared_free};
    return v->w != NULL;
}

static void env_close(enc_env *v, cu_clouds *m) {
    if (m) cu_clouds_destroy(m);
    if (v->w) cu_world_destroy(v->w);
    if (v->scene) cu_scene_free(&v->sc);
    cu_jobs_shutdown();
}

/* The hashes of e's 9 layers as the textures hold them; with ref, also of its images encoded here,
 * with imgs copies of them (both need the images kept). */
static bool read_layers(cu_clouds *m, cu_entity e, const fake *f, uint64_t got[9], uint64_t *ref, cu_image *imgs) {
    for (int k = 0; k < 9; k++) {
        uint32_t id = cu_clouds_view_texture(m, e, k);
        const cu_image *img = ref || imgs ? cu_clouds_view_image(m, e, k) : NULL;
        bool have = id > 0 && id <= MAX_TEX && (img || !(ref || imgs));
        CHECK(have);
        if (!have) return false;
        got[k] = f->hash[id];
        if (imgs) CHECK(img_dup(&imgs[k], img));
        if (ref) {
            cu_texenc te;
            cu_error err = {0};
            CHECK(cu_texenc_encode(img, CU_TEXENC_LA_RGTC, &te, &err) == 0);
            ref[k] = enc_hash(&te);
            cu_texenc_free(&te);
        }
    }
    return true;
}

/* Bake the scene's cloud with `threads` workers; the hashes of its 9 layers (ring + under) as the
 * textures hold them, and of the delivered images encoded here. */
static bool bake_imgs(int threads, uint64_t got[9], uint64_t ref[9], fake *f, cu_image imgs[9]) {
    enc_env v;
    bool ok = env_open(&v, threads, f);
    cu_clouds *m = ok ? cu_clouds_import(v.w, &(cu_clouds_desc){.scene = &v.sc, .gpu = v.gpu, .keep_images = true}) : NULL;
    cu_entity e = m ? cu_clouds_spawn_one(m, 0, NULL) : (cu_entity){0};
    ok = e.id && cu_clouds_bake_all(m, v.w, 120);
    CHECK(ok);
    ok = ok && read_layers(m, e, f, got, ref, imgs);
    env_close(&v, m);
    return ok;
}

static bool bake(int threads, uint64_t got[9], uint64_t ref[9], fake *f) { return bake_imgs(threads, got, ref, f, NULL); }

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

/* Load the folder into a module with `threads` workers (on_main: the former path); the hashes of
 * the 9 layers as the textures hold them; imgs (optional) get copies of the loaded images. */
static bool load(int threads, bool on_main, const char *dir, uint64_t got[9], fake *f, cu_image imgs[9],
                 cu_clouds_stats *st) {
    enc_env v;
    cu_error err = {0};
    bool ok = env_open(&v, threads, f);
    cu_clouds *m = ok ? cu_clouds_import(v.w, &(cu_clouds_desc){.scene = &v.sc, .gpu = v.gpu, .keep_images = true,
                                                                .no_bake = true, .load_on_main = on_main})
                      : NULL;
    cu_entity e = m ? cu_clouds_spawn_one(m, 0, NULL) : (cu_entity){0};
    int loaded = 0;
    ok = e.id && cu_clouds_load_manifest(m, dir, &loaded, &err) == 0;
    CHECK_MSG(ok && loaded == 1, "load: %s (%d loaded)", err.msg, loaded);
    ok = ok && loaded == 1;
    if (ok) {
        cu_world_progress(v.w, 0);
        CHECK_EQ_INT(cu_clouds_incomplete(m), 0);
        *st = cu_clouds_query_stats(m);
    }
    ok = ok && read_layers(m, e, f, got, NULL, imgs);
    env_close(&v, m);
    return ok;
}

TEST(layer_encode, bake_folder_loads_on_the_workers) {
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/layer_encode_bake", cu_test_tmpdir());
    cu_scene sc;
    cu_error err = {0};
    if (cu_scene_load_memory(&sc, k_scene, strlen(k_scene), "test", &err)) { CHECK_MSG(0, "%s", err.msg); return; }
    cu_bake_report rep;
    cu_status bst = cu_bake_scene(&(cu_bake_desc){.scene = &sc, .out_dir = dir, .threads = 2}, &rep, &err);
    cu_scene_free(&sc);
    CHECK_MSG(bst == 0, "bake: %s", err.msg);
    if (bst) return;
    /* the fresh bake of the same cloud in memory (its images kept), for the slots' contents */
    uint64_t fg[9], fr[9];
    fake ff;
    cu_image fresh[9] = {{0}};
    if (!bake_imgs(2, fg, fr, &ff, fresh)) return;
    uint64_t g1[9], g2[9], g0[9];
    fake f1, f2, f0;
    cu_image li[9] = {{0}};
    cu_clouds_stats s1, s2, s0;
    if (!load(1, false, dir, g1, &f1, li, &s1) || !load(2, false, dir, g2, &f2, NULL, &s2) ||
        !load(2, true, dir, g0, &f0, NULL, &s0))
        return;
    for (int k = 0; k < 9; k++) {
        CHECK_MSG(g1[k] == g2[k], "slot %d: the folder's layer differs with 1 and 2 threads", k);
        CHECK_MSG(g1[k] == g0[k], "slot %d: the folder's layer differs from the load on the main thread", k);
        /* the loaded image, encoded here: the same blocks */
        cu_texenc te;
        CHECK(cu_texenc_encode(&li[k], CU_TEXENC_LA_RGTC, &te, &err) == 0);
        CHECK_MSG(enc_hash(&te) == g1[k], "slot %d: the worker's blocks differ from the loaded image's encoding", k);
        cu_texenc_free(&te);
    }
    for (int i = 0; i < 2; i++) {
        const fake *f = i ? &f2 : &f1;
        CHECK_EQ_INT(f->made_main, 0);          /* nothing encoded on the main thread */
        CHECK_EQ_INT(f->prepared_on_main, 0);
        CHECK_EQ_INT(f->made_prepared, 9);      /* every layer from a worker's encoding */
        CHECK_EQ_INT(f->prepared, 9);
    }
    CHECK_EQ_INT(f0.made_main, 9); /* the former path: every layer encoded on the main thread */
    CHECK_EQ_INT(f0.prepared, 0);
    CHECK(s1.views_loaded == 10 && s2.views_loaded == 10 && s0.views_loaded == 10); /* 8 ring, under, map */
    /* each slot holds its own view: within the rounding of the 8-bit straight sRGB files of the
     * freshly baked one (compared in that encoding; a transparent texel's colour is undefined) */
    int worst = 0;
    for (int k = 0; k < 9; k++) {
        CHECK(fresh[k].width == li[k].width && fresh[k].height == li[k].height);
        if (fresh[k].width != li[k].width || fresh[k].height != li[k].height) continue;
        size_t nb = (size_t)li[k].width * (size_t)li[k].height * 4;
        uint8_t *a = malloc(nb), *b = malloc(nb);
        if (a && b) {
            cu_image_to_rgba8(&fresh[k], a);
            cu_image_to_rgba8(&li[k], b);
            for (size_t p = 0; p < nb; p++) {
                if (a[p | 3] == 0 && b[p | 3] == 0) continue;
                int d = abs((int)a[p] - (int)b[p]);
                if (d > worst) worst = d;
            }
        }
        free(a);
        free(b);
    }
    CHECK_MSG(worst <= 1, "a loaded slot differs from the fresh bake's by %d/255", worst);
    printf("layer_encode: a bake folder's 9 layers encoded on the workers, the same blocks with 1 and 2 threads and "
           "as the main thread's load; main thread %.2f ms CPU (1 worker), %.2f ms (2), %.2f ms loading on it\n",
           1000 * s1.load_main_cpu_s, 1000 * s2.load_main_cpu_s, 1000 * s0.load_main_cpu_s);
    for (int k = 0; k < 9; k++) {
        cu_image_free(&li[k]);
        cu_image_free(&fresh[k]);
    }
}

/* The background load: the same blocks as the synchronous one, nothing voxelised or baked for a
 * set whose files are all there, and a missing file baked (on a worker) instead. */
static bool load_async(const char *dir, uint64_t got[9], fake *f, cu_clouds_stats *st, bool *early_full) {
    enc_env v;
    cu_error err = {0};
    bool ok = env_open(&v, 2, f);
    cu_clouds *m = ok ? cu_clouds_import(v.w, &(cu_clouds_desc){.scene = &v.sc, .gpu = v.gpu, .keep_images = true}) : NULL;
    cu_entity e = m ? cu_clouds_spawn_one(m, 0, NULL) : (cu_entity){0};
    int queued = 0;
    ok = e.id && cu_clouds_load_manifest_async(m, dir, &queued, &err) == 0;
    CHECK_MSG(ok && queued == 1, "load: %s (%d queued)", err.msg, queued);
    *early_full = ok && cu_clouds_query_stats(m).views_loaded > 0;
    ok = ok && cu_clouds_bake_all(m, v.w, 120);
    CHECK(ok);
    if (ok) *st = cu_clouds_query_stats(m);
    ok = ok && read_layers(m, e, f, got, NULL, NULL);
    env_close(&v, m);
    return ok;
}

TEST(layer_encode, bake_folder_loads_in_the_background) {
    char dir[1024], dir2[1024];
    snprintf(dir, sizeof dir, "%s/layer_encode_async", cu_test_tmpdir());
    snprintf(dir2, sizeof dir2, "%s/layer_encode_async_missing", cu_test_tmpdir());
    cu_scene sc;
    cu_error err = {0};
    if (cu_scene_load_memory(&sc, k_scene, strlen(k_scene), "test", &err)) { CHECK_MSG(0, "%s", err.msg); return; }
    cu_bake_report rep;
    bool baked = cu_bake_scene(&(cu_bake_desc){.scene = &sc, .out_dir = dir, .threads = 2}, &rep, &err) == 0 &&
                 cu_bake_scene(&(cu_bake_desc){.scene = &sc, .out_dir = dir2, .threads = 2}, &rep, &err) == 0;
    cu_scene_free(&sc);
    CHECK_MSG(baked, "bake: %s", err.msg);
    if (!baked) return;
    uint64_t gs[9], ga[9], gm[9];
    fake fs, fa, fm;
    cu_clouds_stats ss, sa, sm;
    bool early = true, early2 = true;
    if (!load(2, false, dir, gs, &fs, NULL, &ss) || !load_async(dir, ga, &fa, &sa, &early)) return;
    CHECK_MSG(!early, "a view was stored before cu_clouds_load_manifest_async returned");
    for (int k = 0; k < 9; k++) CHECK_MSG(ga[k] == gs[k], "slot %d: the background load's blocks differ", k);
    CHECK_EQ_INT(fa.made_main, 0);
    CHECK_EQ_INT(fa.prepared_on_main, 0);
    CHECK_EQ_INT(fa.made_prepared, 9);
    CHECK(sa.views_loaded == 10 && sa.voxelisations == 0 && sa.fulls == 0); /* nothing baked */
    /* a ring view's file gone: the other files load, that view is baked on a worker */
    char gone[1200];
    snprintf(gone, sizeof gone, "%s/cloud_0_a/view_003.png", dir2);
    FILE *probe = fopen(gone, "rb");
    CHECK_MSG(probe != NULL, "no %s in the bake folder", gone);
    if (!probe) return;
    fclose(probe);
    CHECK(remove(gone) == 0);
    if (!load_async(dir2, gm, &fm, &sm, &early2)) return;
    CHECK(sm.views_loaded == 9 && sm.voxelisations == 1 && sm.fulls >= 1);
    CHECK_EQ_INT(fm.made_main, 0);
    CHECK_EQ_INT(fm.prepared_on_main, 0);
    for (int k = 0; k < 9; k++)
        if (k != 3) CHECK_MSG(gm[k] == gs[k], "slot %d: a loaded view differs when another is baked", k);
    printf("layer_encode: background load of 10 files (nothing baked); with one file gone 9 loaded, 1 view baked\n");
}
