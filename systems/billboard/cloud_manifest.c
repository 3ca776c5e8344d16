/* cloud_manifest.c — filling the view cache from a bake folder (manifest.json of docs/contract.md §6.5, written
 * by cloud_bake/manifest.c), so a run can show clouds baked earlier by `cumulus bake` instead of
 * baking them again (paper §6.1: the images are made in a pre-processing step).
 *
 * A manifest cloud is used only when its hash equals the hash this run would bake under
 * (cu_bake_hash of the scene cloud with the run's settings): a stale folder is ignored cloud by
 * cloud, never shown. PNGs hold straight sRGB; cu_image_read_png gives premultiplied linear. The
 * manifest is read through engine/doc's positioned reader, so a refused name is reported at the
 * line and column of its value.
 */
#include <inttypes.h>
#include <limits.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "billboard/billboard_internal.h"
#include "core/util.h"
#include "doc/doc.h"
#include "plan/plan.h"

#define MANIFEST_MAX_DEPTH 64 /* JSON nesting a manifest may use (cloud_bake/manifest.c writes 5) */

/* Member key of o as a node of that kind, else NULL. */
static const cu_doc_node *member(const cu_doc_node *o, const char *key, cu_doc_kind kind) {
    const cu_doc_node *v = cu_doc_find(o, key);
    return v && v->kind == kind ? v : NULL;
}

static const char *str_of(const cu_doc_node *o, const char *key) {
    const cu_doc_node *v = member(o, key, CU_DOC_STRING);
    return v ? v->str : NULL;
}

/* A view's "index" (-1 when it is no number or out of int range). */
static int index_of(const cu_doc_node *v) {
    const cu_doc_node *idx = member(v, "index", CU_DOC_NUMBER);
    return idx && idx->num > INT_MIN && idx->num < INT_MAX ? (int)idx->num : -1;
}

/* Elements of an array node (0 when it is none). */
static int count_of(const cu_doc_node *arr) { return arr && arr->kind == CU_DOC_ARRAY ? arr->count : 0; }

/* Size and mtime of a file (0 when it cannot be read): what tells an edited PNG (hot reload). */
static uint64_t file_sig(const char *path) {
    struct stat st;
    if (stat(path, &st) != 0) return 0;
    uint64_t h = cu_fnv1a64(&st.st_size, sizeof st.st_size, 1469598103934665603ull);
    h = cu_fnv1a64(&st.st_mtim, sizeof st.st_mtim, h);
    return h ? h : 1;
}

/* Every file a manifest names is relative to its folder and, under a contained policy
 * (cu_clouds_desc.paths; `cumulus` unless --allow-any-path), stays inside it: a manifest from
 * elsewhere must not make the program read ../../etc/passwd. Checked for the whole manifest
 * before anything is loaded, so a refused manifest loads nothing; the message names
 * manifest.json:LINE:COL and the key. */
static cu_status check_names(const cu_path_policy *paths, const char *dir, const cu_doc *doc,
                             const cu_doc_node *clouds, cu_error *err) {
    if (!paths->contained) return 0;
    int ci = 0;
    for (const cu_doc_node *c = clouds->child; c; c = c->next, ci++) {
        const cu_doc_node *views = cu_doc_find(c, "views");
        int nv = count_of(views);
        for (int q = 0; q < nv + 2; q++) {
            const cu_doc_node *v = q < nv ? cu_doc_element(views, q) : cu_doc_find(c, q == nv ? "under" : "transmittance");
            const cu_doc_node *file = member(v, "file", CU_DOC_STRING);
            if (!file) continue;
            char out[2048], key[96], where[2100];
            cu_error pe = {0};
            if (!cu_path_resolve_in(paths->assets_dir, dir, file->str, "manifest", false, out, sizeof out, &pe)) continue;
            if (q < nv) snprintf(key, sizeof key, "clouds[%d].views[%d].file", ci, q);
            else snprintf(key, sizeof key, "clouds[%d].%s.file", ci, q == nv ? "under" : "transmittance");
            cu_doc_where(doc, file, false, where, sizeof where);
            cu_error_set(err, CU_EXIT_INPUT, "%s: %s: %s", where, key, pe.msg);
            return CU_EXIT_INPUT;
        }
    }
    return 0;
}

/* Read DIR/manifest.json into *doc (caller cu_doc_free, also after a failure) and its "clouds"
 * array; `path` gets the manifest's path for messages. A missing file is CU_EXIT_IO, anything that
 * is not a bake manifest (e.g. half written during a hot reload: the next change is looked at
 * again) CU_EXIT_INPUT, and so is a manifest naming a file outside its folder (check_names). */
static cu_status read_manifest(const cu_clouds *m, const char *dir, char *path, size_t cap, cu_doc *doc,
                               const cu_doc_node **clouds, cu_error *err) {
    snprintf(path, cap, "%s/manifest.json", dir);
    memset(doc, 0, sizeof *doc);
    *clouds = NULL;
    size_t len = 0;
    char *text = cu_read_file(path, &len, 64u << 20, err);
    if (!text) return CU_EXIT_IO;
    cu_doc_problem pe;
    cu_status st = cu_doc_parse(doc, text, len, path, MANIFEST_MAX_DEPTH, &pe);
    free(text);
    if (st == CU_EXIT_IO) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
        return st;
    }
    const cu_doc_node *arr = st ? NULL : member(doc->root, "clouds", CU_DOC_ARRAY);
    if (!arr) {
        char where[2100];
        cu_doc_where_off(doc, st ? pe.off : 0, where, sizeof where);
        cu_error_set(err, CU_EXIT_INPUT, "%s: not a bake manifest (no \"clouds\" array)", where);
        return CU_EXIT_INPUT;
    }
    if ((st = check_names(&m->d.paths, dir, doc, arr, err))) return st;
    *clouds = arr;
    return 0;
}

/* The hash set vs has in a bake folder, and what the folder holds of it (*products). A
 * bake that follows a plan (`cumulus bake --plan`, cu_bake_scene_planned) folds the plan's
 * selection (products, resolutions) into the hash (cu_bake_hash_select), so a run following the
 * same plan finds its sets there, and a run without a plan (vs->hash: the full set) never takes
 * a pruned set for a full one. */
static uint64_t folder_hash(const cu_clouds *m, const cu_view_set *vs, unsigned *products) {
    *products = CU_BAKE_ALL;
    const cu_plan *p = m->d.plan;
    if (!p || vs->plan_index < 0 || vs->plan_index >= p->cloud_count) return vs->hash;
    const cu_plan_cloud *pc = &p->clouds[vs->plan_index];
    cu_bake_select sel = {.products = pc->products & CU_BAKE_ALL, .resolution = pc->resolution,
                          .trans_resolution = pc->trans_resolution};
    *products = sel.products;
    return cu_bake_hash_select(&vs->desc, &vs->s, &vs->sun, &sel);
}

/* The next set from *i on whose folder hash (the plan's selection included) is manifest cloud c's
 * and whose ring-view count is what that selection holds; *i moves past it, *pr gets the products.
 * NULL when no set is left. The one matching rule of loading and of watching a bake folder. */
static cu_view_set *next_match(cu_clouds *m, const cu_doc_node *c, int *i, unsigned *pr) {
    const char *hash = str_of(c, "hash");
    if (!hash) return NULL;
    const cu_doc_node *views = member(c, "views", CU_DOC_ARRAY);
    int total = views ? views->count : -1;
    for (; *i < m->set_count; (*i)++) {
        cu_view_set *vs = &m->sets[*i];
        char hex[17];
        snprintf(hex, sizeof hex, "%016" PRIx64, folder_hash(m, vs, pr));
        if (strcmp(hex, hash) != 0 || total != ((*pr & CU_BAKE_RING) ? vs->n : 0)) continue;
        (*i)++;
        return vs;
    }
    return NULL;
}

/* ---- loading a folder off the main thread (docs/sky_scale.md §3) ----------------------------------
 * One job per file: the PNG's decode and, for a ring or under layer, gpu.layer_prepare (the compact
 * encoding, or the encoded layer from the runtime's layer cache) run on an engine/jobs worker; the
 * calling thread only stores each result (the texture made of the prepared blocks). Results are
 * stored in the manifest's order, each as soon as it and every one before it have arrived, with at
 * most LOAD_WINDOW files in flight (so a large folder never holds more than that many decoded
 * images): textures, the GPU cache's order and every event are those of a load on one thread, and
 * the blocks are the same bytes whichever thread encoded them. */
#define LOAD_WINDOW 16

typedef struct load_item {
    int group;           /* index into the groups: one matched (manifest cloud, set) */
    int slot;            /* -1: a view with a bad index or no file (fails); -2: nothing to load */
    char path[2048];
    cu_clouds_gpu gpu;   /* what the worker calls (layer_prepare of ring and under layers) */
    bool layer;
    cu_image img;        /* worker outputs */
    void *prep;
    int state;           /* 0 in flight, 1 decoded, 2 failed (set on the main thread at delivery) */
    char msg[sizeof(cu_error){0}.msg];
} load_item;

typedef struct load_group {
    int set;
    int items, stored;
    bool ok;
} load_group;

static cu_status load_run(cu_job_ctx *ctx, void *data) {
    load_item *it = data;
    cu_status st = cu_image_read_png(&it->img, it->path, &ctx->err);
    if (!st && it->layer && it->gpu.layer_prepare) it->prep = it->gpu.layer_prepare(it->gpu.user, &it->img);
    return st;
}

static void load_done(cu_job job, cu_job_state state, void *data, const cu_error *err) {
    (void)job;
    load_item *it = data;
    it->state = state == CU_JOB_DONE ? 1 : 2;
    if (it->state == 2) snprintf(it->msg, sizeof it->msg, "%s", err && err->msg[0] ? err->msg : "cannot be read");
}

static void load_drop(cu_job job, void *data) {
    (void)job;
    load_item *it = data;
    it->state = 2;
    snprintf(it->msg, sizeof it->msg, "load cancelled");
}

static void item_free(cu_clouds *m, load_item *it) {
    cu_image_free(&it->img);
    if (it->prep && m->d.gpu.layer_prepared_free) m->d.gpu.layer_prepared_free(m->d.gpu.user, it->prep);
    it->prep = NULL;
}

/* Start item i: on a worker when the job system runs and the module does not load on the main
 * thread, else here and now (the former path: decode, then the layer made when stored). */
static void item_start(cu_clouds *m, load_item *it) {
    if (it->slot == -2) {
        it->state = 1;
        return;
    }
    if (it->slot < 0) {
        it->state = 2;
        snprintf(it->msg, sizeof it->msg, "a view index out of range");
        return;
    }
    bool workers = !m->d.load_on_main && cu_jobs_valid();
    if (workers && cu_jobs_submit(&(cu_job_desc){.run = load_run, .done = load_done, .drop = load_drop, .data = it,
                                                 .priority = 4000, .name = "cloud_load"}).id)
        return;
    cu_error e = {0};
    it->state = cu_image_read_png(&it->img, it->path, &e) ? 2 : 1;
    if (it->state == 2) snprintf(it->msg, sizeof it->msg, "%s", e.msg);
}

/* Store a delivered item into its slot (main thread). */
static void item_store(cu_clouds *m, load_item *it, load_group *g) {
    cu_view_set *vs = &m->sets[g->set];
    if (it->slot == -2) return;
    if (it->state != 1 || vs->slots[it->slot].busy) { /* a bake in flight fills a busy slot */
        if (it->state != 1) g->ok = false;
        item_free(m, it);
        return;
    }
    cu_clouds_slot_store_prepared(m, vs, it->slot, &it->img, it->prep);
    it->prep = NULL;
    vs->slots[it->slot].file_sig = file_sig(it->path);
    m->stats.views_loaded++;
    CU_EVENT(CU_EV_TEXTURE_SWAPPED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("slot", it->slot), CU_EVF_STR("level", "full"),
             CU_EVF_STR("file", it->path), CU_EVF_INT("generation", vs->gen),
             CU_EVF_STR("state", vs->state == CU_VIEWS_FULL ? "full" : "preview"));
}

/* Every view of a matched cloud stored (or failed): counted, or its missing views left to bake. */
static void group_end(cu_clouds *m, const load_group *g, const load_item *bad, const char *path, const char *dir,
                      int *loaded, cu_error *err) {
    cu_view_set *vs = &m->sets[g->set];
    if (!g->ok) {
        if (err && bad) cu_error_set(err, CU_EXIT_IO, "%s", bad->msg);
        CU_WARN("CLOUDS", "%s: cloud '%s': incomplete bake (%s); missing views are baked", path, vs->desc.name,
                bad ? bad->msg : "?");
        for (int k = 0; k < vs->n + 2; k++)
            if (vs->slots[k].state == SLOT_FAILED) vs->slots[k].state = SLOT_EMPTY;
        cu_clouds_set_refresh(vs);
        return;
    }
    if (loaded) (*loaded)++;
    CU_EVENT(CU_EV_CACHE_HIT, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_HASH("hash", vs->hash), CU_EVF_STR("dir", dir));
}

/* The files of every matched cloud, in the manifest's order (ring views, under view, map). */
static bool collect(cu_clouds *m, const char *dir, const cu_doc_node *clouds, load_item **items, int *n,
                    load_group **groups, int *ng) {
    int cap = 0, gcap = 0;
    bool *taken = calloc((size_t)m->set_count + 1, 1); /* a set two manifest clouds match loads once */
    if (!taken) return false;
    for (const cu_doc_node *c = clouds->child; c; c = c->next) {
        unsigned pr;
        cu_view_set *vs;
        for (int i = 0; (vs = next_match(m, c, &i, &pr));) {
            if (vs->state == CU_VIEWS_FULL || vs->inflight > 0 || taken[vs - m->sets]) continue;
            taken[vs - m->sets] = true;
            const cu_doc_node *views = member(c, "views", CU_DOC_ARRAY);
            const cu_doc_node *u = cu_doc_find(c, "under"), *t = cu_doc_find(c, "transmittance");
            /* a product the selection leaves out is null there and not wanted here */
            int want = count_of(views) + ((pr & CU_BAKE_UNDER) && u ? 1 : 0) + ((pr & CU_BAKE_TRANS) && t ? 1 : 0);
            bool none = want == 0; /* nothing to load (the plan keeps no product): one empty item */
            if (none) want = 1;
            if (*n + want > cap || *ng + 1 > gcap) {
                int nc = cap ? 2 * cap : 64, ngc = gcap ? 2 * gcap : 16;
                while (nc < *n + want) nc *= 2;
                load_item *ni = realloc(*items, (size_t)nc * sizeof *ni);
                if (ni) *items = ni;
                load_group *gi = ni ? realloc(*groups, (size_t)ngc * sizeof *gi) : NULL;
                if (gi) *groups = gi;
                if (!ni || !gi) {
                    free(taken);
                    return false;
                }
                cap = nc;
                gcap = ngc;
            }
            load_group *g = &(*groups)[(*ng)++];
            *g = (load_group){.set = (int)(vs - m->sets), .ok = true};
            for (int q = 0; q < want; q++) {
                int nv = count_of(views);
                const cu_doc_node *v = q < nv ? cu_doc_element(views, q) : NULL;
                int k = q < nv ? index_of(v) : (q == nv && (pr & CU_BAKE_UNDER) && u) ? vs->n : vs->n + 1;
                const char *file = q < nv ? str_of(v, "file") : str_of(k == vs->n ? u : t, "file");
                load_item *it = &(*items)[(*n)++];
                memset(it, 0, sizeof *it);
                it->group = *ng - 1;
                g->items++;
                if (none) {
                    it->slot = -2;
                    continue;
                }
                it->slot = (q < nv && (k < 0 || k >= vs->n)) || !file ? -1 : k;
                if (file) snprintf(it->path, sizeof it->path, "%s/%s", dir, file);
                it->layer = k <= vs->n;
                it->gpu = m->d.gpu;
            }
        }
    }
    free(taken);
    return true;
}

/* The manifest of bake folder dir read (its path written to path) and its files collected into
 * items and their groups; on failure nothing is left allocated. */
static cu_status read_items(cu_clouds *m, const char *dir, char *path, size_t cap, load_item **items, int *n,
                            load_group **groups, int *ng, cu_error *err) {
    cu_doc doc;
    const cu_doc_node *clouds;
    cu_status rst = read_manifest(m, dir, path, cap, &doc, &clouds, err);
    if (rst) {
        cu_doc_free(&doc);
        return rst;
    }
    bool ok = collect(m, dir, clouds, items, n, groups, ng);
    cu_doc_free(&doc);
    if (ok) return 0;
    free(*items);
    free(*groups);
    *items = NULL;
    *groups = NULL;
    cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
    return CU_EXIT_IO;
}

cu_status cu_clouds_load_manifest(cu_clouds *m, const char *dir, int *loaded, cu_error *err) {
    if (loaded) *loaded = 0;
    double t0 = cu_wall_seconds(), c0 = cu_thread_cpu_seconds();
    char path[2048];
    load_item *items = NULL;
    load_group *groups = NULL;
    int n = 0, ng = 0;
    cu_status rst = read_items(m, dir, path, sizeof path, &items, &n, &groups, &ng, err);
    if (rst) return rst;
    const load_item **bad = ng ? calloc((size_t)ng, sizeof *bad) : NULL;
    int started = 0;
    for (int cur = 0; cur < n;) {
        while (started < n && started - cur < LOAD_WINDOW) item_start(m, &items[started++]);
        load_item *it = &items[cur];
        if (it->state == 0) { /* in flight: deliver what arrived, wait a little for the rest */
            cu_jobs_flush(0.004); /* sleeps on the completion queue; the workers stay LOAD_WINDOW files ahead */
            continue;
        }
        load_group *g = &groups[it->group];
        item_store(m, it, g);
        if (!g->ok && bad && !bad[it->group]) bad[it->group] = it;
        if (++g->stored == g->items) group_end(m, g, bad ? bad[it->group] : NULL, path, dir, loaded, err);
        cur++;
    }
    free(bad);
    free(items);
    free(groups);
    for (int i = 0; i < m->set_count; i++) /* what the bake folder could not give */
        if (m->sets[i].state != CU_VIEWS_FULL)
            CU_EVENT(CU_EV_CACHE_MISS, CU_EVF_STR("cloud", m->sets[i].desc.name), CU_EVF_HASH("hash", m->sets[i].hash),
                     CU_EVF_STR("dir", dir));
    m->stats.load_wall_s += cu_wall_seconds() - t0;
    m->stats.load_main_cpu_s += cu_thread_cpu_seconds() - c0;
    return 0;
}

cu_status cu_clouds_load_manifest_async(cu_clouds *m, const char *dir, int *queued, cu_error *err) {
    if (m->d.load_on_main || !cu_jobs_valid()) return cu_clouds_load_manifest(m, dir, queued, err);
    if (queued) *queued = 0;
    double t0 = cu_wall_seconds(), c0 = cu_thread_cpu_seconds();
    char path[2048];
    load_item *items = NULL;
    load_group *groups = NULL;
    int n = 0, ng = 0;
    cu_status rst = read_items(m, dir, path, sizeof path, &items, &n, &groups, &ng, err);
    if (rst) return rst;
    /* a file that is not named well or cannot be submitted is left to the bake */
    for (int g = 0, i = 0; g < ng; g++) {
        int sent = 0;
        for (; i < n && items[i].group == g; i++)
            if (items[i].slot >= 0 && cu_clouds_load_submit(m, groups[g].set, items[i].slot, items[i].path, file_sig(items[i].path)))
                sent++;
        if (sent == 0) continue;
        if (queued) (*queued)++;
        const cu_view_set *vs = &m->sets[groups[g].set];
        CU_EVENT(CU_EV_CACHE_HIT, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_HASH("hash", vs->hash), CU_EVF_STR("dir", dir),
                 CU_EVF_INT("queued", sent));
    }
    free(items);
    free(groups);
    m->stats.load_wall_s += cu_wall_seconds() - t0;
    m->stats.load_main_cpu_s += cu_thread_cpu_seconds() - c0;
    return 0;
}

/* ---- hot reload --------------------------------------------------------------------------------- */

enum { WALK_REFRESH, WALK_WATCH };

/* Visit the view files of the manifest's clouds that match a set of this run. */
static cu_status walk(cu_clouds *m, const char *dir, int mode, int *count, cu_error *err) {
    char path[2048];
    cu_doc doc;
    const cu_doc_node *clouds;
    cu_status rst = read_manifest(m, dir, path, sizeof path, &doc, &clouds, err);
    if (rst) {
        cu_doc_free(&doc);
        return rst;
    }
    for (const cu_doc_node *c = clouds->child; c; c = c->next) {
        unsigned pr;
        cu_view_set *vs;
        for (int i = 0; (vs = next_match(m, c, &i, &pr));) {
            const cu_doc_node *views = cu_doc_find(c, "views");
            for (int q = 0; q < vs->n + 2; q++) {
                const cu_doc_node *v = q < vs->n ? cu_doc_element(views, q)
                                                 : cu_doc_find(c, q == vs->n ? "under" : "transmittance");
                int k = q < vs->n ? index_of(v) : q;
                const char *file = v ? str_of(v, "file") : NULL;
                if (k < 0 || k >= vs->n + 2 || !file) continue;
                char fp[2048];
                snprintf(fp, sizeof fp, "%s/%s", dir, file);
                cu_view_slot *sl = &vs->slots[k];
                uint64_t sig = file_sig(fp);
                if (mode == WALK_WATCH) {
                    /* a baseline for views baked in this run; and the file's folder is watched */
                    if (sl->file_sig == 0 && sig) sl->file_sig = sig;
                    char sub[2048];
                    snprintf(sub, sizeof sub, "%s", fp);
                    char *slash = strrchr(sub, '/');
                    if (slash && slash - sub > (ptrdiff_t)strlen(dir)) {
                        *slash = 0;
                        bool seen = false;
                        for (int b = 0; b < m->bake_item_count; b++) seen |= m->bake_dirs_seen[b] == cu_fnv1a64(sub, strlen(sub), 7);
                        if (!seen && m->bake_item_count < (int)(sizeof m->bake_items / sizeof *m->bake_items)) {
                            cu_error e2 = {0};
                            cu_watch_item it = cu_watch_add(m->watch, sub, NULL, &e2);
                            if (it.id) {
                                m->bake_dirs_seen[m->bake_item_count] = cu_fnv1a64(sub, strlen(sub), 7);
                                m->bake_items[m->bake_item_count++] = it.id;
                            }
                        }
                    }
                    continue;
                }
                if (!sig || sig == sl->file_sig || sl->busy || sl->state == SLOT_QUEUED) continue;
                cu_image img = {0};
                cu_error e2 = {0};
                if (cu_image_read_png(&img, fp, &e2)) {
                    /* still being written (or broken): keep what is shown, look again next change */
                    CU_WARN("RELOAD", "%s: %s (keeping the view shown)", fp, e2.msg);
                    continue;
                }
                cu_clouds_slot_store(m, vs, k, &img);
                sl->file_sig = sig;
                cu_clouds_set_refresh(vs);
                CU_EVENT(CU_EV_TEXTURE_SWAPPED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("slot", k),
                         CU_EVF_STR("level", "full"), CU_EVF_STR("file", fp), CU_EVF_INT("generation", vs->gen));
                if (count) (*count)++;
            }
        }
    }
    cu_doc_free(&doc);
    return 0;
}

cu_status cu_clouds_manifest_refresh(cu_clouds *m, const char *dir, int *swapped, cu_error *err) {
    if (swapped) *swapped = 0;
    return walk(m, dir, WALK_REFRESH, swapped, err);
}

cu_status cu_clouds_manifest_watch_subdirs(cu_clouds *m, const char *dir, cu_error *err) {
    if (!m->watch) return 0;
    cu_status st = walk(m, dir, WALK_WATCH, NULL, err);
    return st == CU_EXIT_IO ? 0 : st; /* no manifest yet: the folder itself is watched */
}
