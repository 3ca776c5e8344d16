/* cloud_reload.c — edits, staleness and hot reload: an edit bumps a set's generation (its jobs
 * are cancelled, their late results dropped, its views baked again), a reload of the scene file
 * matches the new clouds to the running sets (kept, edited, added, removed), and the watches of
 * the scene file and the bake folder feed cu_clouds_update.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "assets/events.h"
#include "assets/watch.h"
#include "billboard/billboard_internal.h"
#include "cloud_model/cloud_model.h"
#include "core/util.h"

/* The scene's sun with the direction set vs was baked under: a change of the sun's direction is
 * a change of light (cu_clouds_set_sun relights), not an edit (docs/time_of_day.md). */
static cu_sun sun_of_set(const cu_sun *scene_sun, const cu_view_set *vs) {
    cu_sun s = *scene_sun;
    for (int k = 0; k < 3; k++) s.direction[k] = vs->sun.direction[k];
    return s;
}

static char *dup_str(const char *t) {
    size_t n = strlen(t) + 1;
    char *r = malloc(n);
    if (r) memcpy(r, t, n);
    return r;
}

void cu_clouds_retire_volume(cu_clouds *m, cu_view_set *vs) {
    if (vs->cv) {
        if (vs->cv_users > 0) {
            if (m->retired_count == m->retired_cap) {
                int cap = m->retired_cap ? 2 * m->retired_cap : 8;
                void *nr = realloc(m->retired, (size_t)cap * sizeof *m->retired);
                if (nr) {
                    m->retired = nr;
                    m->retired_cap = cap;
                }
            }
            /* out of memory: the volume leaks rather than being freed under a worker */
            if (m->retired_count < m->retired_cap) m->retired[m->retired_count++] = (struct cu_retired_volume){vs->cv, vs->cv_users};
        } else {
            cu_clouds_volume_free(vs->cv);
        }
        vs->cv = NULL;
    }
    vs->cv_users = 0;
    vs->cv_lit = false;
}

/* Bump set si's generation: cancel its jobs by key, drop its views (never show a stale image),
 * bake again from the set's current desc/settings/sun. */
void cu_clouds_set_invalidate(cu_clouds *m, int si, const char *why) {
    cu_view_set *vs = &m->sets[si];
    int cancelled = vs->inflight > 0 && cu_jobs_valid() ? cu_jobs_cancel_key(cu_clouds_set_key(m, vs)) : 0;
    m->stale_inflight += vs->inflight;
    vs->inflight = 0;
    cu_clouds_retire_volume(m, vs);
    if (m->gcache) cu_gpu_cache_evict_hash(m->gcache, cu_clouds_layer_key(vs, 0).hash);
    vs->gen++;
    for (int k = 0; k < vs->n + 2; k++) {
        cu_image_free(&vs->slots[k].img);
        memset(&vs->slots[k], 0, sizeof vs->slots[k]);
    }
    if (vs->s.views != vs->n) {
        cu_view_slot *ns = calloc((size_t)vs->s.views + 2, sizeof *ns);
        if (ns) {
            free(vs->slots);
            vs->slots = ns;
            vs->n = vs->s.views;
        } else {
            vs->s.views = vs->n; /* out of memory: keep the ring size */
        }
    }
    vs->prep = PREP_NONE;
    vs->preview = 0;
    vs->relight = 0;
    vs->radius = fmax(cu_cloud_bounding_radius(&vs->desc), 1.0);
    vs->hash = cu_bake_hash(&vs->desc, &vs->s, &vs->sun);
    cu_bake_shadow_map_place(&vs->desc, vs->radius, cu_v3_from(vs->sun.direction), cu_clouds_plan_trans_res(m, vs), &vs->sm);
    vs->has_sm = true;
    vs->version++;
    vs->t_edit = cu_wall_seconds();
    vs->t_preview = vs->t_full = vs->t_onscreen_full = 0;
    cu_clouds_set_refresh(vs);
    m->dispatch_idle = false;
    m->stats.edits++;
    m->stats.cancelled += (uint64_t)cancelled;
    CU_EVENT("cloud-edited", CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("generation", vs->gen),
             CU_EVF_INT("cancelled", cancelled), CU_EVF_STR("why", why), CU_EVF_HASH("hash", vs->hash));
}

/* Entities showing set si follow its desc: radius, ring size, and the centre where it was the old
 * position (instances placed elsewhere stay). A change notification goes out for each. */
static void sync_entities(cu_clouds *m, int si, const double old_pos[3]) {
    cu_view_set *vs = &m->sets[si];
    m->in_edit = true;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views}});
    while (cu_iter_next(&it)) {
        cu_cloud_c *c = cu_iter_column(&it, 0);
        cu_cloud_views_c *v = cu_iter_column(&it, 1);
        for (int i = 0; i < it.count; i++) {
            if (c[i].scene_index != si) continue;
            if (old_pos && c[i].center[0] == old_pos[0] && c[i].center[1] == old_pos[1] && c[i].center[2] == old_pos[2])
                for (int k = 0; k < 3; k++) c[i].center[k] = vs->desc.position[k];
            c[i].radius = vs->radius;
            c[i].views = vs->n;
            c[i].view_distance = vs->s.view_distance > 0 ? vs->s.view_distance : CU_BLEND_DEFAULT_VIEW_DISTANCE;
            c[i].bake_elevation = cu_blend_bake_elevation(c[i].center[1], 0.0, c[i].view_distance);
            v[i].state = vs->state;
            v[i].ready = vs->ready_ring;
            v[i].total = vs->n;
            cu_modified(m->world, it.entities[i], m->c.cloud);
        }
    }
    m->in_edit = false;
}

/* A Cloud component changed: a new height is an edit of the baked images (docs/contract.md §4.1: the ring
 * observers stand on the ground, so the elevation they see the cloud at changes); a horizontal
 * move only moves the billboard. */
void cu_clouds_observe_cloud(cu_world *w, cu_entity e, cu_component c, uint32_t event, const void *value, void *user) {
    (void)w; (void)c;
    cu_clouds *m = user;
    const cu_cloud_c *cc = value;
    /* a cu_set that adds the component emits ADDED, SET, CHANGED: an entity spawned anywhere
     * (an instance at its own height) is not an edit */
    if (event & CU_EVENT_ADDED) {
        m->added_id = e.id;
        m->added_stage = 1;
        return;
    }
    if (event & CU_EVENT_SET) {
        if (m->added_id == e.id && m->added_stage == 1) m->added_stage = 2;
        else m->added_id = 0;
        return;
    }
    if (m->added_id == e.id && m->added_stage == 2) {
        m->added_id = 0;
        return;
    }
    if (m->in_edit || m->destroying || !cc) return;
    if (cc->scene_index < 0 || cc->scene_index >= m->set_count) return;
    cu_view_set *vs = &m->sets[cc->scene_index];
    if (!isfinite(cc->center[1]) || fabs(cc->center[1] - vs->desc.position[1]) <= 1e-6) return;
    for (int k = 0; k < 3; k++) vs->desc.position[k] = cc->center[k];
    cu_clouds_set_invalidate(m, cc->scene_index, "moved");
}

cu_status cu_clouds_edit(cu_clouds *m, int i, const cu_cloud_desc *desc) {
    if (!m || !desc || i < 0 || i >= m->set_count) {
        CU_ERROR("CLOUDS", "edit: no cloud %d", i);
        return CU_EXIT_INPUT;
    }
    cu_clouds_plan_unshare_all(m, i, true);
    cu_view_set *vs = &m->sets[i];
    cu_cloud_desc nd;
    if (!cu_reflect_copy(&cu_type_cloud, &nd, desc)) return CU_EXIT_IO;
    double old[3] = {vs->desc.position[0], vs->desc.position[1], vs->desc.position[2]};
    cu_reflect_free(&cu_type_cloud, &vs->desc);
    vs->desc = nd;
    cu_clouds_set_invalidate(m, i, "edited");
    sync_entities(m, i, old);
    return 0;
}

/* The set of a cloud a reload removed: its undelivered jobs are cancelled and count as stale
 * (deliveries find no set with their uid and are dropped), the volume they read is retired, its
 * textures and images are freed at once. */
static void set_release(cu_clouds *m, cu_view_set *vs) {
    int cancelled = vs->inflight > 0 && cu_jobs_valid() ? cu_jobs_cancel_key(cu_clouds_set_key(m, vs)) : 0;
    m->stats.cancelled += (uint64_t)cancelled;
    m->stale_inflight += vs->inflight;
    vs->inflight = 0;
    cu_clouds_retire_volume(m, vs);
    CU_EVENT("cloud-edited", CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("generation", vs->gen),
             CU_EVF_INT("cancelled", cancelled), CU_EVF_STR("why", "removed"), CU_EVF_HASH("hash", vs->hash));
    if (m->gcache) cu_gpu_cache_evict_hash(m->gcache, cu_clouds_layer_key(vs, 0).hash);
    for (int k = 0; vs->slots && k < vs->n + 2; k++) cu_image_free(&vs->slots[k].img);
    free(vs->slots);
    cu_reflect_free(&cu_type_cloud, &vs->desc);
    memset(vs, 0, sizeof *vs);
}

/* Entities of removed sets are destroyed, the others follow their set's new index. */
static bool remap_entities(cu_clouds *m, const int *remap, int old_count) {
    cu_entity *gone = NULL;
    int ng = 0, cap = 0;
    bool ok = true;
    m->in_edit = true;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views}});
    while (cu_iter_next(&it)) {
        cu_cloud_c *c = cu_iter_column(&it, 0);
        cu_cloud_views_c *v = cu_iter_column(&it, 1);
        for (int i = 0; i < it.count; i++) {
            int si = c[i].scene_index;
            if (si < 0 || si >= old_count) continue;
            int ni = remap[si];
            if (ni < 0) {
                if (ng == cap) {
                    cap = cap ? 2 * cap : 16;
                    cu_entity *t = realloc(gone, (size_t)cap * sizeof *t);
                    if (!t) { ok = false; continue; }
                    gone = t;
                }
                gone[ng++] = it.entities[i];
            } else if (ni != si) {
                c[i].scene_index = ni;
                v[i].set = (uint32_t)(ni + 1);
                cu_modified(m->world, it.entities[i], m->c.cloud);
            }
        }
    }
    for (int i = 0; i < ng; i++) cu_entity_destroy(m->world, gone[i]);
    free(gone);
    m->in_edit = false;
    return ok;
}

/* Which running set each of the nn clouds of own continues (match: new cloud → old set, -1 added;
 * remap: old set → new index, -1 removed): the same name first (the editor's identity of a
 * cloud); then, among the rest, a set baked with the same hash (a renamed cloud keeps its
 * views); then the set at the same index (renamed and edited in place: rebaked, but its
 * entities stay). What is left over is added (new set, entity, bake) or removed. */
static void match_sets(cu_clouds *m, const cu_scene *own, int nn, int *match, int *remap) {
    const int no = m->set_count;
    for (int o = 0; o < no; o++) remap[o] = -1;
    for (int i = 0; i < nn; i++) {
        match[i] = -1;
        for (int o = 0; o < no && match[i] < 0; o++)
            if (remap[o] < 0 && strcmp(own->clouds[i].name, m->sets[o].desc.name) == 0) match[i] = o, remap[o] = i;
    }
    for (int i = 0; i < nn; i++) {
        if (match[i] >= 0) continue;
        cu_bake_settings s = cu_clouds_settings_for(m, own, i);
        for (int o = 0; o < no && match[i] < 0; o++) {
            if (remap[o] >= 0) continue;
            cu_sun sun = sun_of_set(&own->sun, &m->sets[o]);
            if (m->sets[o].hash == cu_bake_hash(&own->clouds[i], &s, &sun) && m->sets[o].n == s.views) match[i] = o, remap[o] = i;
        }
    }
    for (int i = 0; i < nn && i < no; i++)
        if (match[i] < 0 && remap[i] < 0) match[i] = i, remap[i] = i;
}

/* The sets change places (clouds added, removed or reordered): removed sets are released with
 * their entities, kept ones move into ns (where the added ones are already made), which
 * becomes m->sets. Returns how many were removed. */
static int restructure_sets(cu_clouds *m, int nn, const int *match, const int *remap, cu_view_set *ns) {
    const int no = m->set_count;
    int removed = 0;
    /* plan shares with a removed cloud end first: a copy that showed the removed original's
     * set gets its entity back and bakes on its own; a removed copy's entity (an entity of
     * its original's set standing at the copy's place) becomes its own, so it goes with it */
    for (int o = 0; o < no; o++)
        if (remap[o] < 0) cu_clouds_plan_unshare_all(m, o, true);
    if (!remap_entities(m, remap, no)) CU_WARN("CLOUDS", "reload: out of memory: entities of removed clouds kept");
    for (int o = 0; o < no; o++)
        if (remap[o] < 0) {
            set_release(m, &m->sets[o]);
            removed++;
        }
    for (int i = 0; i < nn; i++)
        if (match[i] >= 0) {
            ns[i] = m->sets[match[i]];
            ns[i].scene_index = i;
        }
    free(m->sets);
    m->sets = ns;
    m->set_count = nn;
    return removed;
}

/* The kept clouds follow own: a changed one is baked again, a moved or renamed one only takes the
 * new desc; their entities follow. Returns how many were baked again. */
static int update_kept(cu_clouds *m, const cu_scene *own, int nn, const int *match) {
    int n = 0;
    for (int i = 0; i < nn; i++) {
        if (match[i] < 0) continue;
        cu_view_set *vs = &m->sets[i];
        cu_bake_settings s = cu_clouds_settings_for(m, own, i);
        cu_sun sun = sun_of_set(&own->sun, vs);
        uint64_t h = cu_bake_hash(&own->clouds[i], &s, &sun);
        const double *np = own->clouds[i].position;
        bool moved = np[0] != vs->desc.position[0] || np[1] != vs->desc.position[1] || np[2] != vs->desc.position[2];
        bool same_name = strcmp(own->clouds[i].name, vs->desc.name) == 0;
        if (h == vs->hash && s.views == vs->n && !moved && same_name) continue;
        /* a changed or moved cloud of a plan share: the copy's entity is set k's, so neither the
         * bake below nor sync_entities would reach it */
        if (h != vs->hash || s.views != vs->n || moved) cu_clouds_plan_unshare_all(m, i, h != vs->hash || s.views != vs->n);
        double old[3] = {vs->desc.position[0], vs->desc.position[1], vs->desc.position[2]};
        cu_cloud_desc nd;
        if (!cu_reflect_copy(&cu_type_cloud, &nd, &own->clouds[i])) continue;
        cu_reflect_free(&cu_type_cloud, &vs->desc);
        vs->desc = nd;
        if (h != vs->hash || s.views != vs->n) {
            vs->s = s;
            vs->sun = sun;
            cu_clouds_set_invalidate(m, i, "reloaded");
            n++;
        }
        sync_entities(m, i, old);
    }
    return n;
}

/* Added clouds: bake from scratch, one entity each at the scene position. Returns how many. */
static int start_added(cu_clouds *m, int nn, const int *match) {
    int added = 0;
    for (int i = 0; i < nn; i++) {
        if (match[i] >= 0) continue;
        cu_view_set *vs = &m->sets[i];
        vs->t_edit = cu_wall_seconds();
        CU_EVENT("cloud-edited", CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("generation", vs->gen),
                 CU_EVF_INT("cancelled", 0), CU_EVF_STR("why", "added"), CU_EVF_HASH("hash", vs->hash));
        cu_clouds_plan_refresh(m, vs);
        if (cu_clouds_planned(m, i)) cu_clouds_spawn_one(m, i, NULL);
        added++;
    }
    return added;
}

cu_status cu_clouds_reload_scene(cu_clouds *m, const cu_scene *sc, int *changed, cu_error *err) {
    if (changed) *changed = 0;
    if (!m || !sc) return CU_EXIT_INPUT;
    const int nn = sc->cloud_count, no = m->set_count;
    cu_scene *own = calloc(1, sizeof *own);
    int *match = malloc((size_t)(nn > 0 ? nn : 1) * sizeof *match);  /* new cloud → old set, -1 added */
    int *remap = malloc((size_t)(no > 0 ? no : 1) * sizeof *remap);  /* old set → new index, -1 removed */
    cu_view_set *ns = calloc((size_t)(nn > 0 ? nn : 1), sizeof *ns);
    bool copied = own && cu_reflect_copy(&cu_type_scene, own, sc);
    if (!copied || !match || !remap || !ns) {
        if (copied) cu_scene_free(own);
        free(own);
        free(match);
        free(remap);
        free(ns);
        cu_error_set(err, CU_EXIT_IO, "out of memory");
        return CU_EXIT_IO;
    }
    match_sets(m, own, nn, match, remap);
    bool ok = true;
    for (int i = 0; i < nn && ok; i++) {
        if (match[i] >= 0) continue;
        ns[i].plan_index = -1;
        ok = cu_clouds_set_init(m, &ns[i], own, i);
    }
    if (!ok) { /* out of memory before anything changed: the running scene stays */
        for (int i = 0; i < nn; i++) {
            if (match[i] >= 0) continue;
            free(ns[i].slots);
            cu_reflect_free(&cu_type_cloud, &ns[i].desc);
        }
        cu_scene_free(own);
        free(own);
        free(match);
        free(remap);
        free(ns);
        cu_error_set(err, CU_EXIT_IO, "out of memory");
        return CU_EXIT_IO;
    }
    int removed = 0;
    bool structural = nn != no;
    for (int o = 0; o < no; o++) structural |= remap[o] != o;
    if (structural) {
        removed = restructure_sets(m, nn, match, remap, ns);
        ns = NULL;
    }
    int n = update_kept(m, own, nn, match);
    int added = start_added(m, nn, match);
    n += added;
    if (structural) m->shadow_key = 0; /* casters came and went: the ground map is recomputed */
    free(ns);
    free(match);
    free(remap);
    if (m->owned_scene) {
        cu_scene_free(m->owned_scene);
        free(m->owned_scene);
    }
    m->owned_scene = own;
    m->scene = own;
    m->dispatch_idle = false;
    cu_clouds_set_sun(m, own->sun.direction); /* its direction relights, never rebakes */
    m->stats.clouds_added += (uint64_t)added;
    m->stats.clouds_removed += (uint64_t)removed;
    if (added || removed) CU_INFO("CLOUDS", "reload: %d cloud(s) added, %d removed", added, removed);
    if (changed) *changed = n;
    return 0;
}

static cu_watch *watcher(cu_clouds *m, cu_error *err) {
    if (!m->watch) m->watch = cu_watch_make(&(cu_watch_desc){0}, err);
    return m->watch;
}

cu_status cu_clouds_watch_scene(cu_clouds *m, const char *path, cu_error *err) {
    if (!m || !path || !watcher(m, err)) return CU_EXIT_IO;
    cu_watch_item it = cu_watch_add(m->watch, path, NULL, err);
    if (!it.id) return CU_EXIT_IO;
    if (m->scene_item) cu_watch_remove(m->watch, (cu_watch_item){m->scene_item});
    m->scene_item = it.id;
    free(m->scene_path);
    m->scene_path = dup_str(path);
    return 0;
}

cu_status cu_clouds_watch_bake_dir(cu_clouds *m, const char *dir, cu_error *err) {
    if (!m || !dir || !watcher(m, err)) return CU_EXIT_IO;
    if (m->bake_item_count >= (int)(sizeof m->bake_items / sizeof *m->bake_items)) {
        cu_error_set(err, CU_EXIT_IO, "too many watched bake folders");
        return CU_EXIT_IO;
    }
    /* the folder itself (manifest.json) and, as the watch is not recursive, every folder below it
     * one level deep (the per-cloud folders of the PNGs) */
    cu_watch_item it = cu_watch_add(m->watch, dir, NULL, err);
    if (!it.id) return CU_EXIT_IO;
    m->bake_items[m->bake_item_count++] = it.id;
    free(m->bake_dir);
    m->bake_dir = dup_str(dir);
    return cu_clouds_manifest_watch_subdirs(m, dir, err);
}

static void reload_scene_file(cu_clouds *m, const cu_watch_event *ev) {
    cu_scene ns;
    memset(&ns, 0, sizeof ns);
    cu_error e = {0};
    if (cu_scene_load_file(&ns, ev->path, &e)) {
        /* a malformed (or half-written) edit: the last good scene keeps running */
        m->stats.reload_failed++;
        CU_ERROR("RELOAD", "%s (keeping the last good scene)", e.msg);
        CU_EVENT(CU_EV_RELOAD_FAILED, CU_EVF_STR("file", ev->path), CU_EVF_STR("error", e.msg));
        cu_watch_retry(m->watch, ev->item);
        cu_scene_free(&ns);
        return;
    }
    int changed = 0;
    double t0 = cu_wall_seconds();
    if (cu_clouds_reload_scene(m, &ns, &changed, &e)) {
        m->stats.reload_failed++;
        CU_ERROR("RELOAD", "%s: %s (keeping the last good scene)", ev->path, e.msg);
        CU_EVENT(CU_EV_RELOAD_FAILED, CU_EVF_STR("file", ev->path), CU_EVF_STR("error", e.msg));
    } else {
        m->stats.reloads++;
        CU_INFO("RELOAD", "%s: %d of %d cloud(s) changed", ev->path, changed, m->set_count);
        CU_EVENT(CU_EV_RELOAD, CU_EVF_STR("file", ev->path), CU_EVF_INT("version", ev->version),
                 CU_EVF_INT("clouds", m->set_count), CU_EVF_INT("changed", changed), CU_EVF_NUM("ms", 1000 * (cu_wall_seconds() - t0)));
    }
    cu_scene_free(&ns);
}

int cu_clouds_update(cu_clouds *m) {
    if (!m || !m->watch) return 0;
    cu_watch_event ev[16];
    int n = cu_watch_poll(m->watch, ev, 16), applied = 0;
    bool bake_changed = false;
    for (int i = 0; i < n; i++) {
        bool is_scene = ev[i].item.id == m->scene_item;
        if (ev[i].kind == CU_WATCH_RETRY) {
            CU_DEBUG("RELOAD", "%s: still being written, retried", ev[i].path);
            CU_EVENT(CU_EV_RELOAD_RETRY, CU_EVF_STR("file", ev[i].path));
            continue;
        }
        if (is_scene) {
            reload_scene_file(m, &ev[i]);
            applied++;
        } else {
            bake_changed = true;
        }
    }
    if (bake_changed && m->bake_dir) {
        int swapped = 0;
        cu_error e = {0};
        if (cu_clouds_manifest_refresh(m, m->bake_dir, &swapped, &e)) {
            CU_WARN("RELOAD", "%s: %s (keeping the views shown)", m->bake_dir, e.msg);
        } else if (swapped > 0) {
            m->stats.files_swapped += (uint64_t)swapped;
            CU_INFO("RELOAD", "%s: %d view(s) re-read", m->bake_dir, swapped);
            CU_EVENT(CU_EV_RELOAD, CU_EVF_STR("file", m->bake_dir), CU_EVF_INT("views", swapped));
            applied++;
        }
        cu_clouds_manifest_watch_subdirs(m, m->bake_dir, &e);
    }
    return applied;
}
