/* api.c — the public embedding API (cumulus/cumulus.h): worlds and clouds behind typed
 * handles, scene load / hot reload, the event queue, queries and the headless bake.
 *
 * A cumulus_world owns a copy of the scene, an ECS world with the cloud runtime module of
 * systems/billboard (cu_clouds_import: bake dispatch, the triple-layer blend of paper §6.2–6.3 and
 * the billboard, shadows) and a pool of cloud handles. Changing the scene (load, hot reload, sun)
 * rebuilds the module from the new scene and re-attaches every live handle by template name, so
 * handles stay valid across reloads. Bake workers are engine/jobs, shared by all worlds and started
 * by the first one; their results are applied in cumulus_update (cu_world_progress +
 * cu_jobs_dowork), the one sync point of the frame.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "api/api_internal.h"
#include "assets/disk_cache.h"
#include "cloud_bake/bake.h"
#include "core/util.h"
#include "jobs/jobs.h"

#define API_MAX_WORLDS 16

static api_world *g_worlds[API_MAX_WORLDS];
static uint32_t g_world_gen[API_MAX_WORLDS];
static int g_jobs_refs;
static bool g_own_jobs;
static api_world *g_log_owner;

int cumulus_version(void) {
    return CUMULUS_VERSION_MAJOR * 10000 + CUMULUS_VERSION_MINOR * 100 + CUMULUS_VERSION_PATCH;
}

/* ---- memory, errors, log ---------------------------------------------------------------------- */

void *api_alloc(const api_world *a, size_t n) {
    void *p = a && a->desc.allocator.alloc ? a->desc.allocator.alloc(n, a->desc.allocator.user) : malloc(n);
    if (p) memset(p, 0, n);
    return p;
}

void api_free(const api_world *a, void *p) {
    if (!p) return;
    if (a && a->desc.allocator.free)
        a->desc.allocator.free(p, a->desc.allocator.user);
    else
        free(p);
}

void api_error(api_world *a, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(a->err, sizeof a->err, fmt, ap);
    va_end(ap);
    CU_WARN("API", "%s", strncmp(a->err, "API: ", 5) == 0 ? a->err + 5 : a->err);
}

static void log_adapter(cu_log_level level, const char *tag, const char *msg, void *user) {
    const api_world *a = user;
    if ((int)level < (int)a->desc.log_level) return;
    a->desc.log((cumulus_log_level)level, tag, msg, a->desc.log_user);
}

/* ---- handles ---------------------------------------------------------------------------------- */

static api_world *world_get(cumulus_world h) {
    uint32_t slot = (h.id & 0xffu);
    if (slot == 0 || slot > API_MAX_WORLDS) return NULL;
    api_world *a = g_worlds[slot - 1];
    if (!a || g_world_gen[slot - 1] != (h.id >> 8)) return NULL;
    return a;
}

static cumulus_cloud cloud_handle(const api_world *a, int i) {
    return (cumulus_cloud){(uint32_t)(i + 1) | (a->clouds[i].gen << 16)};
}

static api_cloud *cloud_get(api_world *a, cumulus_cloud c) {
    if (!a) return NULL;
    int i = (int)(c.id & 0xffffu) - 1;
    if (i < 0 || i >= a->max_clouds) return NULL;
    api_cloud *p = &a->clouds[i];
    if (!p->alive || (p->gen & 0xffffu) != (c.id >> 16)) return NULL;
    return p;
}

static int cloud_alloc(api_world *a) {
    for (int i = 0; i < a->max_clouds; i++)
        if (!a->clouds[i].alive) {
            api_cloud *p = &a->clouds[i];
            uint32_t gen = p->gen;
            memset(p, 0, sizeof *p);
            p->gen = gen;
            p->alive = true;
            p->last_state = -1;
            return i;
        }
    return -1;
}

static void cloud_free(api_cloud *p) {
    p->alive = false;
    p->gen = (p->gen + 1) & 0xffffu;
    if (p->gen == 0) p->gen = 1;
}

/* ---- events ----------------------------------------------------------------------------------- */

static void event_push(api_world *a, cumulus_event ev, const char *msg) {
    int cap = a->desc.max_events;
    if (a->ev_count == cap) { /* drop the oldest */
        a->ev_head = (a->ev_head + 1) % cap;
        a->ev_count--;
    }
    int at = (a->ev_head + a->ev_count) % cap;
    ev.message = NULL;
    a->ev[at] = ev;
    int keep = (int)sizeof a->ev_msg[at] - 1; /* a longer message is cut to its slot */
    snprintf(a->ev_msg[at], sizeof a->ev_msg[at], "%.*s", keep, msg ? msg : "");
    a->ev_count++;
}

bool cumulus_poll_event(cumulus_world world, cumulus_event *event) {
    api_world *a = world_get(world);
    if (!a || !event || a->ev_count == 0) return false;
    *event = a->ev[a->ev_head];
    snprintf(a->ev_out, sizeof a->ev_out, "%s", a->ev_msg[a->ev_head]);
    event->message = a->ev_out;
    a->ev_head = (a->ev_head + 1) % a->desc.max_events;
    a->ev_count--;
    return true;
}

/* ---- the cloud module ------------------------------------------------------------------------- */

static int scene_find(const cu_scene *s, const char *name) {
    for (int i = 0; i < s->cloud_count; i++)
        if (strcmp(s->clouds[i].name, name) == 0) return i;
    return -1;
}

static void module_release(api_world *a) {
    if (a->m) cu_clouds_destroy(a->m);
    a->m = NULL;
    if (a->w) cu_world_destroy(a->w);
    a->w = NULL;
    if (a->gl) api_gl_scene_release(a);
}

/* (Re)make the module from a->scene and attach every live handle; new scene clouds get handles. */
static cu_status module_build(api_world *a, cu_error *err) {
    module_release(a);
    a->w = cu_world_make(&(cu_world_desc){.name = "cumulus"});
    cu_clouds_desc cd = {.scene = &a->scene, .views = a->desc.views, .resolution = a->desc.resolution,
                         .voxels = a->desc.voxels, .orders = a->desc.orders};
    if (a->gl) cd.gpu = api_gl_gpu(a);
    a->m = a->w ? cu_clouds_import(a->w, &cd) : NULL;
    if (!a->m) {
        module_release(a);
        cu_error_set(err, CU_EXIT_IO, "API: cannot set up the cloud module");
        return CU_EXIT_IO;
    }
    a->comp = cu_clouds_query_components(a->m);
    bool *seen = calloc((size_t)a->scene.cloud_count + 1, 1);
    if (!seen) {
        module_release(a);
        cu_error_set(err, CU_EXIT_IO, "API: out of memory");
        return CU_EXIT_IO;
    }
    for (int i = 0; i < a->max_clouds; i++) {
        api_cloud *p = &a->clouds[i];
        if (!p->alive) continue;
        int si = scene_find(&a->scene, p->name);
        if (si < 0 || (p->from_scene && seen[si])) {
            cloud_free(p); /* its template is gone from the new scene */
            continue;
        }
        if (p->from_scene) {
            seen[si] = true;
            memcpy(p->pos, a->scene.clouds[si].position, sizeof p->pos);
        }
        p->e = cu_clouds_spawn_one(a->m, si, p->pos);
        p->last_ready = 0;
        p->last_state = -1;
    }
    for (int si = 0; si < a->scene.cloud_count; si++) {
        if (seen[si]) continue;
        int i = cloud_alloc(a);
        if (i < 0) {
            CU_WARN("API", "cloud pool full (%d): scene cloud '%s' has no handle", a->max_clouds,
                    a->scene.clouds[si].name);
            break;
        }
        api_cloud *p = &a->clouds[i];
        p->from_scene = true;
        snprintf(p->name, sizeof p->name, "%s", a->scene.clouds[si].name);
        memcpy(p->pos, a->scene.clouds[si].position, sizeof p->pos);
        p->e = cu_clouds_spawn_one(a->m, si, p->pos);
    }
    free(seen);
    if (a->has_cam)
        cu_clouds_set_observer(a->m, cu_v3_from(a->cam.eye), cu_v3_from(a->cam.look));
    else
        cu_clouds_set_observer(a->m, cu_v3_from(a->scene.camera.eye), cu_v3_from(a->scene.camera.look));
    if (a->bake_dir[0]) {
        int loaded = 0;
        cu_error e = {0};
        /* background bakes: the folder's files load on the workers too, the views arrive in cumulus_update */
        if ((a->desc.sync_bake ? cu_clouds_load_manifest : cu_clouds_load_manifest_async)(a->m, a->bake_dir, &loaded, &e))
            CU_WARN("API", "bake folder not used: %s", e.msg);
    }
    if (a->gl) {
        cu_status st = api_gl_scene(a, err);
        if (st) return st;
    }
    if (a->desc.sync_bake && !cu_clouds_bake_all(a->m, a->w, 0))
        CU_WARN("API", "%d cloud(s) could not be baked completely", cu_clouds_incomplete(a->m));
    return 0;
}

static void file_mtime(const char *path, struct timespec *out) {
    struct stat st;
    memset(out, 0, sizeof *out);
    if (path[0] && stat(path, &st) == 0) *out = st.st_mtim;
}

static bool same_clouds(const cu_scene *x, const cu_scene *y) {
    if (x->cloud_count != y->cloud_count) return false;
    for (int i = 0; i < x->cloud_count; i++)
        if (strcmp(x->clouds[i].name, y->clouds[i].name) != 0) return false;
    return true;
}

/* The same clouds (names, order) as the running module: let the runtime diff the scenes
 * (cu_clouds_reload_scene): only clouds whose bake hash changed are baked again, the others keep
 * their views. Scene-cloud handles follow the new positions; added clouds stay where they are. */
static bool module_reload(api_world *a, const cu_scene *old, cu_error *err) {
    if (!a->m || !same_clouds(old, &a->scene)) return false;
    int changed = 0;
    if (cu_clouds_reload_scene(a->m, &a->scene, &changed, err)) return false;
    for (int i = 0; i < a->max_clouds; i++) {
        api_cloud *p = &a->clouds[i];
        if (!p->alive) continue;
        int si = scene_find(&a->scene, p->name);
        if (p->from_scene && si >= 0) memcpy(p->pos, a->scene.clouds[si].position, sizeof p->pos);
    }
    CU_INFO("API", "scene reloaded in place: %d cloud(s) to bake again", changed);
    if (a->gl && api_gl_scene(a, err)) return false;
    if (a->desc.sync_bake && !cu_clouds_bake_all(a->m, a->w, 0))
        CU_WARN("API", "%d cloud(s) could not be baked completely", cu_clouds_incomplete(a->m));
    return true;
}

/* Replace the scene with s (taken over) and reload or rebuild; on failure the old scene is restored. */
static cumulus_result scene_replace(api_world *a, cu_scene *s, const char *path) {
    cu_scene old = a->scene;
    bool had = a->has_scene;
    a->scene = *s;
    a->has_scene = true;
    memset(s, 0, sizeof *s);
    cu_error err = {0};
    if (had && module_reload(a, &old, &err)) {
        /* done in place */
    } else if (module_build(a, &err)) {
        cu_scene_free(&a->scene);
        a->scene = old;
        a->has_scene = had;
        if (had) {
            cu_error e2 = {0};
            module_build(a, &e2);
        }
        api_error(a, "%s", err.msg);
        return (cumulus_result)err.status;
    }
    if (had) cu_scene_free(&old);
    snprintf(a->scene_path, sizeof a->scene_path, "%s", path ? path : "");
    file_mtime(a->scene_path, &a->mtime);
    a->scene_version++;
    event_push(a, (cumulus_event){.type = CUMULUS_EVENT_SCENE_LOADED, .scene_version = a->scene_version},
               path ? path : "(memory)");
    return CUMULUS_OK;
}

cumulus_result cumulus_load_file(cumulus_world world, const char *path) {
    api_world *a = world_get(world);
    if (!a) return CUMULUS_ERROR_INPUT;
    if (!path) {
        api_error(a, "API: cumulus_load_file: path is NULL");
        return CUMULUS_ERROR_INPUT;
    }
    cu_scene s;
    cu_error err = {0};
    if (cu_scene_load_file(&s, path, &err)) {
        api_error(a, "%s", err.msg);
        return (cumulus_result)err.status;
    }
    return scene_replace(a, &s, path);
}

cumulus_result cumulus_load_memory(cumulus_world world, const char *json, size_t length, const char *name) {
    api_world *a = world_get(world);
    if (!a) return CUMULUS_ERROR_INPUT;
    if (!json) {
        api_error(a, "API: cumulus_load_memory: json is NULL");
        return CUMULUS_ERROR_INPUT;
    }
    cu_scene s;
    cu_error err = {0};
    if (cu_scene_load_memory(&s, json, length, name ? name : "(memory)", &err)) {
        api_error(a, "%s", err.msg);
        return (cumulus_result)err.status;
    }
    return scene_replace(a, &s, NULL);
}

cumulus_result cumulus_load_default(cumulus_world world) {
    api_world *a = world_get(world);
    if (!a) return CUMULUS_ERROR_INPUT;
    cu_scene s;
    cu_error err = {0};
    if (cu_scene_load_default(&s, &err)) {
        api_error(a, "%s", err.msg);
        return (cumulus_result)err.status;
    }
    return scene_replace(a, &s, NULL);
}

/* ---- world ------------------------------------------------------------------------------------ */

static cumulus_world_desc desc_defaults(const cumulus_world_desc *d) {
    cumulus_world_desc r = d ? *d : (cumulus_world_desc){0};
    if (r.threads <= 0) r.threads = cu_jobs_desc_defaults(&(cu_jobs_desc){0}).threads;
    if (r.upload_budget_bytes == 0) r.upload_budget_bytes = 16u << 20;
    if (r.cache_budget_bytes == 0) r.cache_budget_bytes = (size_t)2 << 30;
    if (r.max_clouds <= 0) r.max_clouds = 4096;
    if (r.max_clouds > 65535) r.max_clouds = 65535;
    if (r.max_events <= 0) r.max_events = 1024;
    return r;
}

cumulus_world cumulus_world_make(const cumulus_world_desc *desc) {
    int slot = -1;
    for (int i = 0; i < API_MAX_WORLDS; i++)
        if (!g_worlds[i]) { slot = i; break; }
    if (slot < 0) {
        CU_ERROR("API", "cumulus_world_make: more than %d worlds", API_MAX_WORLDS);
        return (cumulus_world){0};
    }
    cumulus_world_desc d = desc_defaults(desc);
    if ((d.allocator.alloc != NULL) != (d.allocator.free != NULL)) {
        CU_ERROR("API", "cumulus_world_make: allocator needs both alloc and free");
        return (cumulus_world){0};
    }
#ifndef CUMULUS_HAVE_GL
    if (d.gl) {
        CU_ERROR("API", "cumulus_world_make: .gl = true but this library was built without GL (CUMULUS_GL=OFF)");
        return (cumulus_world){0};
    }
#endif
    api_world tmp = {.desc = d};
    api_world *a = api_alloc(&tmp, sizeof *a);
    if (!a) return (cumulus_world){0};
    a->desc = d;
    a->max_clouds = d.max_clouds;
    a->clouds = api_alloc(a, sizeof *a->clouds * (size_t)a->max_clouds);
    a->ev = api_alloc(a, sizeof *a->ev * (size_t)d.max_events);
    a->ev_msg = api_alloc(a, sizeof *a->ev_msg * (size_t)d.max_events);
    if (!a->clouds || !a->ev || !a->ev_msg) goto fail;
    for (int i = 0; i < a->max_clouds; i++) a->clouds[i].gen = 1;
    if (d.cache_dir && d.cache_dir[0])
        snprintf(a->cache_dir, sizeof a->cache_dir, "%s", d.cache_dir);
    else
        cu_disk_cache_default_dir(a->cache_dir, sizeof a->cache_dir);
    a->desc.cache_dir = a->cache_dir;
    if (d.assets_dir) snprintf(a->assets_dir, sizeof a->assets_dir, "%s", d.assets_dir);
    a->desc.assets_dir = d.assets_dir ? a->assets_dir : NULL;
    if (d.log) {
        cu_log_set_sink(log_adapter, a);
        g_log_owner = a;
    }
    if (g_jobs_refs == 0 && !cu_jobs_valid()) {
        if (cu_jobs_setup(&(cu_jobs_desc){.threads = d.threads})) goto fail;
        g_own_jobs = true;
    }
    g_jobs_refs++;
    if (d.gl) {
        cu_error err = {0};
        if (api_gl_begin(a, &err)) {
            CU_ERROR("API", "cumulus_world_make: %s", err.msg);
            if (--g_jobs_refs == 0 && g_own_jobs) {
                cu_jobs_shutdown();
                g_own_jobs = false;
            }
            goto fail;
        }
    }
    g_worlds[slot] = a;
    g_world_gen[slot] = (g_world_gen[slot] + 1) & 0xffffffu;
    if (g_world_gen[slot] == 0) g_world_gen[slot] = 1;
    return (cumulus_world){(uint32_t)(slot + 1) | (g_world_gen[slot] << 8)};
fail:
    if (g_log_owner == a) {
        cu_log_set_sink(NULL, NULL);
        g_log_owner = NULL;
    }
    api_free(a, a->clouds);
    api_free(a, a->ev);
    api_free(a, a->ev_msg);
    api_free(a, a);
    return (cumulus_world){0};
}

void cumulus_world_destroy(cumulus_world world) {
    api_world *a = world_get(world);
    if (!a) return;
    g_worlds[(world.id & 0xffu) - 1] = NULL;
    module_release(a);
    if (a->gl) api_gl_end(a);
    if (a->has_scene) cu_scene_free(&a->scene);
    if (--g_jobs_refs == 0 && g_own_jobs) {
        cu_jobs_shutdown();
        g_own_jobs = false;
    }
    if (g_log_owner == a) {
        cu_log_set_sink(NULL, NULL);
        g_log_owner = NULL;
    }
    api_free(a, a->clouds);
    api_free(a, a->ev);
    api_free(a, a->ev_msg);
    api_free(a, a);
}

bool cumulus_world_valid(cumulus_world world) { return world_get(world) != NULL; }

cumulus_world_desc cumulus_query_world_desc(cumulus_world world) {
    api_world *a = world_get(world);
    return a ? a->desc : (cumulus_world_desc){0};
}

const char *cumulus_last_error(cumulus_world world) {
    api_world *a = world_get(world);
    return a ? a->err : "API: invalid world handle";
}

/* ---- clouds and sun --------------------------------------------------------------------------- */

cumulus_cloud cumulus_cloud_add(cumulus_world world, const cumulus_cloud_desc *desc) {
    api_world *a = world_get(world);
    if (!a) return (cumulus_cloud){0};
    if (!a->has_scene || !a->m) {
        api_error(a, "API: cumulus_cloud_add: no scene loaded");
        return (cumulus_cloud){0};
    }
    if (!desc || !desc->template_name) {
        api_error(a, "API: cumulus_cloud_add: template_name is required");
        return (cumulus_cloud){0};
    }
    int si = scene_find(&a->scene, desc->template_name);
    if (si < 0) {
        api_error(a, "API: cumulus_cloud_add: no cloud '%s' in the scene", desc->template_name);
        return (cumulus_cloud){0};
    }
    for (int k = 0; k < 3; k++)
        if (!isfinite(desc->position[k])) {
            api_error(a, "API: cumulus_cloud_add: position is not finite");
            return (cumulus_cloud){0};
        }
    int i = cloud_alloc(a);
    if (i < 0) {
        api_error(a, "API: cumulus_cloud_add: cloud pool full (%d)", a->max_clouds);
        return (cumulus_cloud){0};
    }
    api_cloud *p = &a->clouds[i];
    snprintf(p->name, sizeof p->name, "%s", desc->template_name);
    memcpy(p->pos, desc->position, sizeof p->pos);
    p->e = cu_clouds_spawn_one(a->m, si, p->pos);
    if (!p->e.id) {
        cloud_free(p);
        api_error(a, "API: cumulus_cloud_add: cannot make the entity");
        return (cumulus_cloud){0};
    }
    return cloud_handle(a, i);
}

bool cumulus_cloud_move(cumulus_world world, cumulus_cloud cloud, const double position[3]) {
    api_world *a = world_get(world);
    api_cloud *p = cloud_get(a, cloud);
    if (!p || !position) return false;
    for (int k = 0; k < 3; k++)
        if (!isfinite(position[k])) return false;
    memcpy(p->pos, position, sizeof p->pos);
    cu_cloud_c *c = cu_get(a->w, p->e, a->comp.cloud);
    if (!c) return false;
    memcpy(c->center, position, sizeof c->center);
    c->bake_elevation = cu_blend_bake_elevation(c->center[1], 0.0, c->view_distance);
    cu_modified(a->w, p->e, a->comp.cloud);
    return true;
}

bool cumulus_cloud_remove(cumulus_world world, cumulus_cloud cloud) {
    api_world *a = world_get(world);
    api_cloud *p = cloud_get(a, cloud);
    if (!p) return false;
    if (a->w) cu_entity_destroy(a->w, p->e);
    cloud_free(p);
    return true;
}

bool cumulus_cloud_valid(cumulus_world world, cumulus_cloud cloud) { return cloud_get(world_get(world), cloud) != NULL; }

bool cumulus_set_sun(cumulus_world world, const double direction[3], const double irradiance[3]) {
    api_world *a = world_get(world);
    if (!a || !direction || !a->has_scene) return false;
    double n = sqrt(direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2]);
    if (!(n > 0) || !isfinite(n)) return false;
    for (int k = 0; k < 3; k++) a->scene.sun.direction[k] = direction[k] / n;
    a->scene.sun.has_time = false; /* the direction given wins over a scene's time of day */
    /* colour and intensity are applied at draw time (views are baked per unit I0): no bake */
    if (irradiance)
        for (int k = 0; k < 3; k++) a->scene.sun.irradiance[k] = irradiance[k] >= 0 ? irradiance[k] : 0;
    /* a new direction is a change of light: the runtime relights from the kept grids and keeps
     * every drawn cloud on screen meanwhile (docs/time_of_day.md); no reload, no log, no allocation */
    if (a->m) cu_clouds_set_sun(a->m, a->scene.sun.direction);
    return true;
}

bool cumulus_set_ambient(cumulus_world world, const double sky[3], const double ground[3]) {
    api_world *a = world_get(world);
    if (!a || !a->has_scene || a->scene.sun.ambient_layout != CU_AMBIENT_SPLIT) return false;
    if (!sky && !ground) {
        a->ambient_set = false;
        return true;
    }
    if (!a->ambient_set) /* the one not given keeps what the frames showed: I0 · sun.ambient */
        for (int k = 0; k < 3; k++) {
            a->ambient[0][k] = a->scene.sun.irradiance[k] * a->scene.sun.ambient[0];
            a->ambient[1][k] = a->scene.sun.irradiance[k] * a->scene.sun.ambient[1];
        }
    a->ambient_set = true;
    for (int k = 0; k < 3; k++) {
        if (sky) a->ambient[0][k] = sky[k] >= 0 && isfinite(sky[k]) ? sky[k] : 0;
        if (ground) a->ambient[1][k] = ground[k] >= 0 && isfinite(ground[k]) ? ground[k] : 0;
    }
    return true; /* the layers are per unit radiance: nothing to bake (docs/time_of_day.md §7) */
}

/* ---- frame ------------------------------------------------------------------------------------ */

static void hot_reload_check(api_world *a, double dt) {
    if (!a->desc.hot_reload || !a->scene_path[0]) return;
    a->reload_wait -= dt;
    if (a->reload_wait > 0) return;
    a->reload_wait = 0.25;
    struct timespec t;
    file_mtime(a->scene_path, &t);
    if (t.tv_sec == a->mtime.tv_sec && t.tv_nsec == a->mtime.tv_nsec) return;
    a->mtime = t; /* a file that fails now is retried when it changes again */
    cu_scene s;
    cu_error err = {0};
    if (cu_scene_load_file(&s, a->scene_path, &err)) {
        event_push(a, (cumulus_event){.type = CUMULUS_EVENT_RELOAD_FAILED, .scene_version = a->scene_version}, err.msg);
        CU_WARN("API", "reload of %s failed, keeping the last good scene: %s", a->scene_path, err.msg);
        return;
    }
    char path[1024];
    snprintf(path, sizeof path, "%s", a->scene_path);
    if (scene_replace(a, &s, path) == CUMULUS_OK) CU_INFO("API", "reloaded %s", path);
}

static void bake_events(api_world *a) {
    for (int i = 0; i < a->max_clouds; i++) {
        api_cloud *p = &a->clouds[i];
        if (!p->alive) continue;
        const cu_cloud_views_c *v = cu_get(a->w, p->e, a->comp.views);
        if (!v) continue;
        cumulus_event ev = {.cloud = cloud_handle(a, i), .views_ready = v->ready, .views_total = v->total,
                            .scene_version = a->scene_version};
        if (v->state == CU_VIEWS_FAILED && p->last_state != CU_VIEWS_FAILED) {
            ev.type = CUMULUS_EVENT_BAKE_FAILED;
            event_push(a, ev, p->name);
        } else if (v->state == CU_VIEWS_FULL && p->last_state != CU_VIEWS_FULL) {
            ev.type = CUMULUS_EVENT_BAKE_DONE;
            event_push(a, ev, p->name);
        } else if (v->ready > p->last_ready && v->state != CU_VIEWS_FULL) {
            ev.type = CUMULUS_EVENT_BAKE_PROGRESS;
            event_push(a, ev, p->name);
        }
        p->last_ready = v->ready;
        p->last_state = v->state;
    }
}

cumulus_result cumulus_update(cumulus_world world, double dt, const cumulus_camera *camera) {
    api_world *a = world_get(world);
    if (!a) return CUMULUS_ERROR_INPUT;
    if (!(dt >= 0) || !isfinite(dt)) dt = 0;
    if (camera) {
        a->cam = *camera;
        a->has_cam = true;
    }
    hot_reload_check(a, dt);
    if (!a->has_scene || !a->m) return CUMULUS_OK;
    cumulus_camera c = a->has_cam ? a->cam : (cumulus_camera){.fov = a->scene.camera.fov};
    if (!a->has_cam) {
        memcpy(c.eye, a->scene.camera.eye, sizeof c.eye);
        memcpy(c.look, a->scene.camera.look, sizeof c.look);
    }
    cu_clouds_set_view(a->m, cu_v3_from(c.eye), cu_v3_from(c.look), c.aspect > 0 ? (c.fov > 0 ? c.fov : 60) : 0,
                       c.aspect);
    cu_world_progress(a->w, dt);
    cu_jobs_dowork(0, 0.002);
    bake_events(a);
    return CUMULUS_OK;
}

/* ---- queries ---------------------------------------------------------------------------------- */

int cumulus_query_cloud_count(cumulus_world world) {
    api_world *a = world_get(world);
    if (!a) return 0;
    int n = 0;
    for (int i = 0; i < a->max_clouds; i++) n += a->clouds[i].alive;
    return n;
}

int cumulus_query_clouds(cumulus_world world, cumulus_cloud *out, int max) {
    api_world *a = world_get(world);
    if (!a || !out) return 0;
    int n = 0;
    for (int pass = 0; pass < 2; pass++)
        for (int i = 0; i < a->max_clouds && n < max; i++)
            if (a->clouds[i].alive && a->clouds[i].from_scene == (pass == 0)) out[n++] = cloud_handle(a, i);
    return n;
}

double cumulus_query_bake_progress(cumulus_world world) {
    api_world *a = world_get(world);
    if (!a || !a->w) return a ? 1.0 : 0.0;
    long ready = 0, total = 0;
    for (int i = 0; i < a->max_clouds; i++) {
        if (!a->clouds[i].alive) continue;
        const cu_cloud_views_c *v = cu_get(a->w, a->clouds[i].e, a->comp.views);
        if (!v) continue;
        ready += v->state == CU_VIEWS_FULL ? v->total : v->ready;
        total += v->total;
    }
    return total > 0 ? (double)ready / (double)total : 1.0;
}

int cumulus_query_bakes_pending(cumulus_world world) {
    api_world *a = world_get(world);
    return a && a->m ? cu_clouds_incomplete(a->m) : 0;
}

bool cumulus_query_gpu(cumulus_world world, cumulus_gpu_info *info) {
    api_world *a = world_get(world);
    if (!a || !info) return false;
    memset(info, 0, sizeof *info);
    if (!a->m) return true;
    cu_clouds_gpu_stats g = cu_clouds_query_gpu(a->m);
    *info = (cumulus_gpu_info){.bytes = g.bytes, .full_bytes = g.full_bytes, .peak_bytes = g.max_bytes,
                               .textures = g.resident};
    return true;
}

bool cumulus_query_cloud(cumulus_world world, cumulus_cloud cloud, cumulus_cloud_info *info) {
    api_world *a = world_get(world);
    api_cloud *p = cloud_get(a, cloud);
    if (!p || !info) return false;
    memset(info, 0, sizeof *info);
    snprintf(info->name, sizeof info->name, "%s", p->name);
    memcpy(info->position, p->pos, sizeof info->position);
    const cu_cloud_c *c = cu_get(a->w, p->e, a->comp.cloud);
    const cu_cloud_views_c *v = cu_get(a->w, p->e, a->comp.views);
    const cu_blend_c *b = cu_get(a->w, p->e, a->comp.blend);
    if (c) info->radius = c->radius;
    if (a->m) cu_clouds_lit_sun(a->m, p->e, info->lit_sun);
    if (v) {
        static const cumulus_cloud_state map[] = {CUMULUS_CLOUD_PENDING, CUMULUS_CLOUD_PREVIEW, CUMULUS_CLOUD_READY,
                                                  CUMULUS_CLOUD_FAILED};
        info->state = v->state >= 0 && v->state <= 3 ? map[v->state] : CUMULUS_CLOUD_INVALID;
        info->views_ready = v->state == CU_VIEWS_FULL ? v->total : v->ready;
        info->views_total = v->total;
    }
    if (b) {
        for (int k = 0; k < 3; k++) {
            info->view[k] = b->view[k];
            info->weight[k] = b->weight[k];
        }
        info->under_weight = b->under_weight;
        info->phi = b->phi;
        info->r = b->r;
        info->a = b->a;
        info->e = b->e;
        info->visible = b->visible != 0;
    }
    return true;
}

/* ---- headless bake ---------------------------------------------------------------------------- */

/* Keep the view cache within cache_budget_bytes: the bake's disk cache (engine/assets/disk_cache.h)
 * evicts least recently used entries (a hit refreshes one), so the scene just baked stays unless
 * it alone exceeds the budget. Returns entries evicted; *bytes = what is left. */
static int cache_trim(api_world *a, const char *cache, uint64_t *bytes) {
    cu_error err = {0};
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = cache, .max_bytes = a->desc.cache_budget_bytes,
                                                                 .format = CU_BAKE_FORMAT_VERSION, .quiet = true},
                                           &err);
    if (!dc) {
        CU_WARN("API", "view cache not trimmed: %s", err.msg);
        return 0;
    }
    uint64_t before = cu_disk_cache_query_stats(dc).evictions;
    cu_disk_cache_gc(dc, a->desc.cache_budget_bytes);
    cu_disk_cache_stats st = cu_disk_cache_query_stats(dc);
    cu_disk_cache_close(dc);
    *bytes = st.bytes;
    int n = (int)(st.evictions - before);
    if (n > 0)
        CU_INFO("API", "view cache trimmed: %d entr%s evicted, %.2f MiB left (budget %.2f MiB)", n, n == 1 ? "y" : "ies",
                (double)st.bytes / (1 << 20), (double)a->desc.cache_budget_bytes / (1 << 20));
    return n;
}

cumulus_result cumulus_bake(cumulus_world world, const cumulus_bake_desc *desc, cumulus_bake_result *result) {
    api_world *a = world_get(world);
    if (!a) return CUMULUS_ERROR_INPUT;
    if (!a->has_scene) {
        api_error(a, "API: cumulus_bake: no scene loaded");
        return CUMULUS_ERROR_INPUT;
    }
    cumulus_bake_desc d = desc ? *desc : (cumulus_bake_desc){0};
    char out[1100];
    cu_error err = {0};
    if (d.out_dir && d.out_dir[0]) {
        snprintf(out, sizeof out, "%s", d.out_dir);
    } else {
        char *json = cu_scene_to_json(&a->scene);
        if (!json) {
            api_error(a, "API: cumulus_bake: out of memory");
            return CUMULUS_ERROR_IO;
        }
        uint64_t h = cu_fnv1a64(json, strlen(json), CU_FNV_OFFSET);
        int s[4] = {a->desc.views, a->desc.resolution, a->desc.voxels, a->desc.orders};
        h = cu_fnv1a64(s, sizeof s, h);
        free(json);
        snprintf(out, sizeof out, "%s/scenes/%016llx", a->cache_dir, (unsigned long long)h);
    }
    if (cu_mkdirs(out, &err)) {
        api_error(a, "%s", err.msg);
        return (cumulus_result)err.status;
    }
    char cache[1100];
    snprintf(cache, sizeof cache, "%s/views", a->cache_dir);
    cu_bake_desc bd = {.scene = &a->scene, .out_dir = out, .cache_dir = cache, .write_float = d.write_float,
                       .threads = a->desc.threads, .views = a->desc.views, .resolution = a->desc.resolution,
                       .voxels = a->desc.voxels, .orders = a->desc.orders};
    cu_bake_report r = {0};
    double t0 = cu_wall_seconds();
    cu_status st = cu_bake_scene(&bd, &r, &err);
    if (st) {
        api_error(a, "%s", err.msg);
        return (cumulus_result)st;
    }
    uint64_t cache_bytes = 0;
    int trimmed = cache_trim(a, cache, &cache_bytes);
    snprintf(a->bake_dir, sizeof a->bake_dir, "%s", out);
    int loaded = 0;
    if (a->m && cu_clouds_load_manifest(a->m, out, &loaded, &err)) {
        api_error(a, "%s", err.msg);
        return (cumulus_result)err.status;
    }
    if (result) {
        *result = (cumulus_bake_result){.clouds = r.clouds, .images = r.images, .cache_hits = r.cache_hits,
                                        .cache_misses = r.cache_misses, .cache_trimmed = trimmed,
                                        .cache_bytes = cache_bytes,
                                        .seconds = cu_wall_seconds() - t0};
        snprintf(result->out_dir, sizeof result->out_dir, "%.1023s", out);
    }
    return CUMULUS_OK;
}

/* ---- GL entry point (gl_api.c does the work) --------------------------------------------------- */

cumulus_result cumulus_render(cumulus_world world, const cumulus_render_desc *desc) {
    api_world *a = world_get(world);
    if (!a) return CUMULUS_ERROR_INPUT;
    if (!a->gl) {
        api_error(a, "API: cumulus_render: the world was made without .gl = true");
        return CUMULUS_ERROR_INPUT;
    }
    if (!desc || desc->width <= 0 || desc->height <= 0) {
        api_error(a, "API: cumulus_render: width and height are required");
        return CUMULUS_ERROR_INPUT;
    }
    if (!a->has_scene) return CUMULUS_OK;
#ifdef CUMULUS_HAVE_GL
    return api_gl_render(a, desc);
#else
    return CUMULUS_ERROR_INPUT;
#endif
}

#ifndef CUMULUS_HAVE_GL
/* Built without GL: a world never has GL state (cumulus_world_make refuses .gl = true), so these are
 * never reached; they exist so api.c links the same way in both builds. */
cu_status api_gl_begin(api_world *a, cu_error *err) {
    (void)a;
    cu_error_set(err, CU_EXIT_IO, "API: built without GL");
    return CU_EXIT_IO;
}
void api_gl_end(api_world *a) { (void)a; }
cu_clouds_gpu api_gl_gpu(api_world *a) {
    (void)a;
    return (cu_clouds_gpu){0};
}
cu_status api_gl_scene(api_world *a, cu_error *err) {
    (void)a;
    (void)err;
    return 0;
}
void api_gl_scene_release(api_world *a) { (void)a; }
cumulus_result api_gl_render(api_world *a, const cumulus_render_desc *d) {
    (void)a;
    (void)d;
    return CUMULUS_ERROR_INPUT;
}
#endif
