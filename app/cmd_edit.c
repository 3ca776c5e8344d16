/* cmd_edit.c — `cumulus edit [SCENE]`: the cloud editor's window (docs/editor.md).
 *
 * The run-time renderer (frame/gfx_scene.h session + the cloud runtime as the cloud source) draws
 * the scene; the editor core (editor/) owns the document, commands and input handling; the
 * overlay (editor/overlay.h, drawn by editor/gl_overlay.c after the frame) shows the property
 * panel, the selection outline (the selected clouds' ellipsoids projected with the renderer's
 * own matrix, cu_renderer_view_proj), the status line and the bake progress bar.
 *
 * Bakes: the window starts engine/jobs itself, so cloud sources never own the workers. The drawn
 * (*front*) source takes the document's edits in place (source_apply): a cloud whose shape or
 * optics changed is re-baked alone with cu_clouds_edit (the other clouds keep their views); the
 * sun, scene bake settings, a cloud's bake override and added/removed clouds go through
 * cu_clouds_source_reload, which re-bakes only what its bake hash says changed. The module was made
 * progressive, so a re-baked cloud shows a 64² preview of its front views first, then full
 * resolution. While a rotate/scale gesture runs, the shape is sent when the mouse rests (or every
 * 0.5 s), only once the previous preview is on screen, and only for a cloud whose last re-bake
 * showed its first views within 0.3 s; on release the final state goes at once. A move needs
 * no bake at all: the entities' Cloud centres are rewritten in place the same frame. Only a change
 * the module cannot take (the shadow mode, the terrain) makes a *back* source that bakes the whole
 * scene and replaces the front once every cloud in it can be drawn.
 *
 * Tests: --script FILE replays frame-stamped events (editor/input_script.h), --screenshot FILE
 * writes the last frame with the overlay, --save-to FILE saves at the end; --frames N quits after
 * N frames. Figures: with --bench the editor prints release → full-resolution-on-screen times and
 * frame times (idle / while a bake runs) on stderr; --bench without --script runs a built-in
 * sequence of six rotate/scale gestures on the scene's first cloud (bench_script).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"
#include "app/clouds.h"
#include "assets/watch.h"
#include "core/util.h"
#include "editor/controller.h"
#include "editor/editor.h"
#include "editor/glfw_input.h"
#include "editor/input_script.h"
#include "editor/overlay.h"
#include "jobs/jobs.h"

typedef struct ed_source {
    void *user;                 /* cloud source state; NULL = none */
    char (*names)[CU_NAME_MAX]; /* scene cloud index → name of what the module holds */
    int count;
    uint64_t revision;          /* document revision it was last synced to */
    double t_made;
    cu_scene synced;            /* the document as the module was last given it */
    bool has_synced;
    double module_since;        /* the last in-place reload (it may have made the module again) */
} ed_source;

static void source_free(ed_source *s) {
    const cu_cloud_source *src = cu_app_clouds();
    if (s->user && src && src->destroy) src->destroy(s->user);
    free(s->names);
    if (s->has_synced) cu_scene_free(&s->synced);
    memset(s, 0, sizeof *s);
}

/* The source now holds the document as it is (names by index, a copy to diff the next edit). */
static void source_synced(ed_source *s, const cu_edoc *d) {
    free(s->names);
    if (s->has_synced) cu_scene_free(&s->synced);
    s->has_synced = cu_reflect_copy(&cu_type_scene, &s->synced, &d->scene);
    s->count = d->scene.cloud_count;
    s->names = calloc((size_t)(s->count ? s->count : 1), sizeof *s->names);
    for (int i = 0; s->names && i < s->count; i++) snprintf(s->names[i], CU_NAME_MAX, "%s", d->scene.clouds[i].name);
    s->revision = d->revision;
}

static bool source_make(ed_source *s, const cu_edoc *d) {
    memset(s, 0, sizeof *s);
    cu_error err = {0};
    /* no plan: the designer's camera goes anywhere and every cloud is edited on its own — a plan's
     * sharing (identical clouds drawn with one baked set) would tie a fresh duplicate to its
     * original, and its camera-bounds pruning would hide clouds the free camera can reach */
    cu_clouds_source_desc sd = {.async = true, .no_plan = true, .bake_dir = getenv("CUMULUS_BAKE_DIR"),
                                .cache_dir = getenv("CUMULUS_CLOUD_CACHE"), .generic_loop = cu_app.generic_loop,
                                .paths = cu_app_paths()};
    if (cu_clouds_source_make(&d->scene, &sd, &s->user, &err)) {
        fprintf(stderr, "cumulus edit: bake: %s\n", err.msg);
        return false;
    }
    source_synced(s, d);
    s->t_made = s->module_since = cu_wall_seconds();
    return true;
}

static void source_adopt(ed_source *s, void *user, const cu_edoc *d) {
    memset(s, 0, sizeof *s);
    s->user = user;
    source_synced(s, d);
}

static int source_index(const ed_source *s, const char *name) {
    for (int i = 0; s->names && i < s->count; i++)
        if (!strcmp(s->names[i], name)) return i;
    return -1;
}

/* The document's changes since the last sync, applied to the drawn source's module in place
 * (the per-cloud rebake, docs/editor.md): a cloud whose shape or optics changed is re-baked alone
 * (cu_clouds_edit: its generation is bumped, the other clouds keep their views); a change the
 * runtime hashes scene-wide (the sun, scene bake settings, the blend modes, a cloud's own bake
 * override) and a changed cloud list (added, deleted, duplicated clouds: matched by name) go
 * through cu_clouds_source_reload (cu_clouds_reload_scene), which re-bakes only the clouds whose
 * bake hash changed and spawns/despawns the others. Moves are not diffed here (source_move).
 * Returns the clouds sent to a re-bake, or -1 when the module cannot take the change (the shadow
 * mode or the terrain are fixed when it is made): then a new source must be made. */
static int source_apply(ed_source *s, const cu_edoc *d) {
    cu_clouds *m = cu_clouds_source_module(s->user);
    if (!m || !s->has_synced) return -1;
    const cu_scene *o = &s->synced, *n = &d->scene;
    if (o->shadows != n->shadows || o->has_terrain != n->has_terrain ||
        !cu_reflect_equal(&cu_type_terrain, &o->terrain, &n->terrain))
        return -1;
    bool reload = o->cloud_count != n->cloud_count || !cu_reflect_equal(&cu_type_sun, &o->sun, &n->sun) ||
                  !cu_reflect_equal(&cu_type_bake, &o->bake, &n->bake) ||
                  !cu_reflect_equal(&cu_type_runtime, &o->runtime, &n->runtime);
    int edits[CU_EDOC_MAX_SELECT], ne = 0;
    for (int i = 0; !reload && i < n->cloud_count; i++) {
        const cu_cloud_desc *a = &o->clouds[i], *b = &n->clouds[i];
        if (strcmp(a->name, b->name)) {
            reload = true;
            break;
        }
        /* the same cloud at the old position: anything else that differs changes its bake */
        cu_cloud_desc t = *b;
        memcpy(t.position, a->position, sizeof t.position);
        if (cu_reflect_equal(&cu_type_cloud, a, &t)) continue;
        cu_bake_settings sa = cu_scene_cloud_bake(o, i), sb = cu_scene_cloud_bake(n, i);
        if (!cu_reflect_equal(&cu_type_bake, &sa, &sb) || ne == CU_EDOC_MAX_SELECT) reload = true;
        else edits[ne++] = i;
    }
    int changed = 0;
    if (reload) {
        cu_error e = {0};
        if (cu_clouds_source_reload(s->user, n, &changed, &e)) {
            if (getenv("CUMULUS_EDIT_DEBUG")) fprintf(stderr, "EDIT: in-place reload refused: %s\n", e.msg);
            return -1;
        }
        /* the source may have made its module again (a changed plan), possibly at the same address:
         * its sets then carry no edit time, this stands for it */
        s->module_since = cu_wall_seconds();
    } else {
        for (int k = 0; k < ne; k++)
            if (cu_clouds_edit(m, edits[k], &n->clouds[edits[k]]) == 0) changed++;
    }
    source_synced(s, d);
    return changed;
}

/* A move needs no bake: rewrite the Cloud centres of the entities in place. */
static void source_move(ed_source *s, const cu_edoc *d) {
    if (!s->user || !s->names) return;
    cu_clouds *m = cu_clouds_source_module(s->user);
    cu_world *w = cu_clouds_source_world(s->user);
    if (!m || !w) return;
    cu_clouds_components cc = cu_clouds_query_components(m);
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {cc.cloud}});
    while (cu_iter_next(&it)) {
        cu_cloud_c *c = cu_iter_column(&it, 0);
        for (int k = 0; k < it.count; k++) {
            if (c[k].scene_index < 0 || c[k].scene_index >= s->count) continue;
            int i = cu_edoc_find(d, s->names[c[k].scene_index]);
            if (i < 0) continue;
            memcpy(c[k].center, d->scene.clouds[i].position, sizeof c[k].center);
            c[k].bake_elevation = cu_blend_bake_elevation(c[k].center[1], 0.0, c[k].view_distance);
        }
    }
}

static int source_pending(const ed_source *s) {
    const cu_cloud_source *src = cu_app_clouds();
    if (!s->user || !src || !src->pending) return 0;
    return src->pending(s->user);
}

/* Every cloud of the source has some view baked (none is still PENDING): it can be drawn. */
static bool source_drawable(const ed_source *s) {
    if (!s->user) return false;
    cu_clouds *m = cu_clouds_source_module(s->user);
    cu_world *w = cu_clouds_source_world(s->user);
    if (!m || !w) return false;
    cu_clouds_components cc = cu_clouds_query_components(m);
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {cc.views}});
    int seen = 0;
    while (cu_iter_next(&it)) {
        const cu_cloud_views_c *v = cu_iter_column(&it, 0);
        for (int k = 0; k < it.count; k++, seen++)
            if (v[k].state == CU_VIEWS_PENDING || v[k].ready == 0) return false;
    }
    return seen >= s->count; /* every cloud's entity is there (none missing from the count) */
}

/* ---- overlay: selection outline ---- */

/* m is the renderer's projection × rotation: geometry is relative to the eye (renderer.h). */
static bool project(const float m[16], const double eye[3], const double pw[3], int w, int h, float *x, float *y) {
    double c[4], p[3] = {pw[0] - eye[0], pw[1] - eye[1], pw[2] - eye[2]};
    for (int r = 0; r < 4; r++) c[r] = m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r];
    if (c[3] <= 1e-3) return false;
    *x = (float)((c[0] / c[3] * 0.5 + 0.5) * w);
    *y = (float)((0.5 - c[1] / c[3] * 0.5) * h);
    return true;
}

static void outline_cloud(cu_ovl *o, const float m[16], const double eye[3], const cu_cloud_desc *c, int w, int h, const float col[4],
                          float width) {
    double cy = cos(c->yaw * M_PI / 180), sy = sin(c->yaw * M_PI / 180);
    for (int k = 0; k < c->ellipsoid_count; k++) {
        const cu_ellipsoid *e = &c->ellipsoids[k];
        for (int plane = 0; plane < 3; plane++) {
            float px = 0, py = 0;
            bool have = false;
            for (int s = 0; s <= 48; s++) {
                double t = 2 * M_PI * s / 48, u = cos(t), v = sin(t), ob[3];
                ob[0] = e->center[0] + e->radii[0] * (plane == 0 ? u : plane == 1 ? u : 0);
                ob[1] = e->center[1] + e->radii[1] * (plane == 0 ? v : plane == 2 ? u : 0);
                ob[2] = e->center[2] + e->radii[2] * (plane == 1 ? v : plane == 2 ? v : 0);
                double wp[3] = {c->position[0] + ob[0] * cy - ob[2] * sy, c->position[1] + ob[1],
                                c->position[2] + ob[0] * sy + ob[2] * cy};
                float x, y;
                bool ok = project(m, eye, wp, w, h, &x, &y);
                if (ok && have) cu_ovl_line(o, px, py, x, y, width, col);
                px = x;
                py = y;
                have = ok;
            }
        }
    }
}

/* ---- figures ---- */

typedef struct ed_stats {
    double *idle, *baking;
    int n_idle, n_baking, cap_idle, cap_baking;
    double release_at;          /* commit time of the last bake-changing gesture; 0 = none pending */
    double bake_from;           /* its final bake started at or after this (the release, or the
                                   gesture's last in-place edit when that was already final) */
    char cloud[CU_NAME_MAX];    /* the gesture's (first selected) cloud */
    bool shown_full_done;
    double shown_after[64];     /* release → every view the frame draws of it is full resolution */
    double ring_after[64];      /* release → its whole ring (and under view, shadow map) is baked */
    double preview_after[64];   /* its final bake's start → its low-resolution preview is in (the
                                   time the re-baked cloud is not drawn) */
    bool preview_done;
    double full_seen_at;        /* its ring was complete (t_full, or the first frame seen so) */
    int n_shown, n_ring, n_preview;
} ed_stats;

/* Ring views baked over every cloud entity of the source (the progress bar). */
static void source_progress(const ed_source *s, int *ready, int *total) {
    *ready = *total = 0;
    cu_clouds *m = cu_clouds_source_module(s->user);
    cu_world *w = cu_clouds_source_world(s->user);
    if (!m || !w) return;
    cu_clouds_components cc = cu_clouds_query_components(m);
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {cc.views}});
    while (cu_iter_next(&it)) {
        const cu_cloud_views_c *v = cu_iter_column(&it, 0);
        for (int k = 0; k < it.count; k++) {
            *ready += v[k].state == CU_VIEWS_FULL ? v[k].total : v[k].ready;
            *total += v[k].total;
        }
    }
}

/* After a release: when the edited cloud's new bake is on screen at full resolution, and when its
 * whole ring is in (the front source; both are the runtime's own stamps, cu_clouds_query_set). A
 * culled cloud is never "on screen": the bench frames the edited cloud. */
static void bench_check(ed_stats *st, const ed_source *front, bool stale, double now, bool print) {
    if (!(st->release_at > 0) || stale) return;
    cu_clouds *m = cu_clouds_source_module(front->user);
    int si = source_index(front, st->cloud);
    if (!m || si < 0) {
        st->release_at = 0; /* the cloud is gone (undone, deleted): nothing to wait for */
        return;
    }
    cu_clouds_set_info inf = cu_clouds_query_set(m, si);
    /* its final bake has not started yet (a module the source made again counts as edited then) */
    double te = fmax(inf.t_edit, front->module_since);
    if (st->bake_from < 0 || te < st->bake_from) return;
    if (!st->preview_done && (inf.t_preview > 0 || inf.t_full > 0)) {
        st->preview_done = true;
        double t = (inf.t_preview > 0 ? inf.t_preview : inf.t_full) - te;
        if (st->n_preview < 64) st->preview_after[st->n_preview++] = t;
        if (print) fprintf(stderr, "EDIT: re-bake -> first views (preview) in: %.3f s\n", t);
    }
    /* t_onscreen_full: the runtime's stamp of the first quads in which every layer drawn of the
     * cloud (front/near/far and under views with a weight, its shadow map) was full resolution */
    if (!st->shown_full_done && inf.t_onscreen_full > 0) {
        st->shown_full_done = true;
        double t = inf.t_onscreen_full - st->release_at;
        if (st->n_shown < 64) st->shown_after[st->n_shown++] = t;
        if (print) fprintf(stderr, "EDIT: release -> every drawn view full resolution: %.3f s\n", t);
    }
    if (inf.state == CU_VIEWS_FULL && !(st->full_seen_at > 0)) st->full_seen_at = now;
    if (inf.t_full > 0) st->full_seen_at = inf.t_full;
    bool unseen = inf.state == CU_VIEWS_FULL && !st->shown_full_done && now - st->full_seen_at > 2;
    if (unseen && print) fprintf(stderr, "EDIT: release -> the cloud was not on screen (culled): no on-screen time\n");
    if (inf.state == CU_VIEWS_FULL && (st->shown_full_done || unseen)) {
        double t = st->full_seen_at - st->release_at;
        if (st->n_ring < 64) st->ring_after[st->n_ring++] = t;
        if (print) fprintf(stderr, "EDIT: release -> whole ring full resolution: %.3f s\n", t);
        st->release_at = 0;
    }
}

static void stat_push(double **a, int *n, int *cap, double v) {
    if (*n == *cap) {
        int c = *cap ? *cap * 2 : 1024;
        double *x = realloc(*a, sizeof *x * (size_t)c);
        if (!x) return;
        *a = x;
        *cap = c;
    }
    (*a)[(*n)++] = v;
}

static int cmp_d(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static void stat_print(const char *what, double *a, int n) {
    if (!n) {
        fprintf(stderr, "EDIT: frame time %s: no frames\n", what);
        return;
    }
    qsort(a, (size_t)n, sizeof *a, cmp_d);
    fprintf(stderr, "EDIT: frame time %s: %d frames, median %.2f ms, p95 %.2f ms, max %.2f ms\n", what, n,
            1e3 * a[n / 2], 1e3 * a[(int)(n * 0.95)], 1e3 * a[n - 1]);
}

static void times_print(const char *what, double *a, int n) {
    if (!n) {
        fprintf(stderr, "EDIT: %s: none measured\n", what);
        return;
    }
    for (int k = 0; k < n; k++) fprintf(stderr, "EDIT: %s #%d: %.3f s\n", what, k, a[k]);
    qsort(a, (size_t)n, sizeof *a, cmp_d);
    fprintf(stderr, "EDIT: %s: median %.3f s over %d gestures (min %.3f, max %.3f)\n", what,
            n % 2 ? a[n / 2] : 0.5 * (a[n / 2 - 1] + a[n / 2]), n, a[0], a[n - 1]);
}

/* `--bench` without a script: the built-in gesture sequence. The first cloud is selected and
 * framed; after the initial bake and 40 idle frames, six gestures on it (rotate, scale
 * alternately: the key, eight mouse steps of 6 px, a click to confirm), each followed by a wait
 * until no bake is pending and 15 idle frames. */
static bool bench_script(cu_ed_script *s) {
    memset(s, 0, sizeof *s);
    enum { G = 6, PER = 40 };
    s->items = calloc(2 + G * PER, sizeof *s->items);
    if (!s->items) return false;
    int f = 1, n = 0;
    s->items[n++] = (cu_ed_script_item){.frame = f, .kind = CU_SCRIPT_WAIT_BAKES};
    f += 40;
    for (int g = 0; g < G; g++) {
        double x = 820, y = 420;
        s->items[n++] = (cu_ed_script_item){.frame = f, .ev = {.type = CU_ED_MOUSE_MOVE, .x = x, .y = y}};
        s->items[n++] = (cu_ed_script_item){.frame = f, .ev = {.type = CU_ED_KEY_DOWN, .key = g % 2 ? 'S' : 'R'}};
        s->items[n++] = (cu_ed_script_item){.frame = f++, .ev = {.type = CU_ED_KEY_UP, .key = g % 2 ? 'S' : 'R'}};
        for (int k = 0; k < 8; k++) {
            x += g % 4 < 2 ? 6 : -6; /* there and back: the cloud keeps its size over the run */
            s->items[n++] = (cu_ed_script_item){.frame = f++, .ev = {.type = CU_ED_MOUSE_MOVE, .x = x, .y = y}};
        }
        s->items[n++] = (cu_ed_script_item){.frame = f, .ev = {.type = CU_ED_MOUSE_DOWN, .x = x, .y = y}};
        s->items[n++] = (cu_ed_script_item){.frame = f++, .ev = {.type = CU_ED_MOUSE_UP, .x = x, .y = y}};
        s->items[n++] = (cu_ed_script_item){.frame = f++, .kind = CU_SCRIPT_WAIT_BAKES};
        f += 15;
    }
    s->items[n++] = (cu_ed_script_item){.frame = f, .ev = {.type = CU_ED_MOUSE_MOVE, .x = 820, .y = 420}};
    s->count = n;
    s->last_frame = f;
    return true;
}

CU_COMMAND(cmd_edit, "edit",
           "[SCENE] [--size WxH] [--script FILE] [--screenshot FILE.png] [--save-to FILE] [--frames N] [--bench]\n"
           "  click select (Shift: multi), drag move (Alt/Ctrl: height), R rotate, S scale, F frame,\n"
           "  right drag orbit (+WASD fly, Tab free-fly), wheel zoom, Ctrl+D duplicate, Delete, Shift+A add,\n"
           "  Ctrl+Z / Ctrl+Shift+Z undo/redo, Ctrl+S save, Esc quit (twice with unsaved changes)",
           "edit cloud placement in a window (select, move, rotate, scale, panel, undo, save)") {
    const char *scene_path = NULL, *script_path = NULL, *shot = NULL, *save_to = NULL;
    int w = 1280, h = 720, frames = 0, r;
    bool bench = false;
    for (int i = 1; i < argc; i++) {
        if ((r = cu_flag_size(argc, argv, &i, "--size", &w, &h))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--script", &script_path))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--screenshot", &shot))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--save-to", &save_to))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--frames", 1, 100000000, &frames))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_bool(argv, &i, "--bench", &bench))) continue;
        if (argv[i][0] == '-' && argv[i][1]) {
            cu_cli_error("edit", "%s: unknown flag", argv[i]);
            return 2;
        }
        if (scene_path) {
            cu_cli_error("edit", "%s: only one scene may be given", argv[i]);
            return 2;
        }
        scene_path = argv[i];
    }
    cu_error err = {0};
    cu_ed_script script = {0};
    cu_path_policy paths = cu_app_paths();
    if (script_path && cu_ed_script_load(&script, script_path, &paths, &err)) {
        cu_cli_error("edit", "--script: %s", err.msg);
        return 2;
    }
    cu_edoc doc;
    cu_status st = cu_edoc_open(&doc, scene_path, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        cu_ed_script_free(&script);
        return st;
    }
    if (!cu_platform_has_display()) {
        cu_cli_error("edit", "no display (DISPLAY and WAYLAND_DISPLAY are unset): the editor needs a window "
                             "(run it under xvfb-run for scripts)");
        cu_edoc_free(&doc);
        cu_ed_script_free(&script);
        return CU_EXIT_IO;
    }
    bool own_jobs = false;
    if (!cu_jobs_valid()) {
        if (cu_jobs_setup(&(cu_jobs_desc){0})) {
            cu_cli_error("edit", "cannot start the bake workers");
            cu_edoc_free(&doc);
            cu_ed_script_free(&script);
            return CU_EXIT_IO;
        }
        own_jobs = true;
    }
    cu_gfx_session sess;
    st = cu_gfx_session_begin_window(&sess, &(cu_window_desc){.width = w, .height = h, .title = "cumulus edit"},
                                     cu_app_gfx_desc(), &err);
    if (st) {
        cu_cli_error("edit", "%s", err.msg);
        if (own_jobs) cu_jobs_shutdown();
        cu_edoc_free(&doc);
        cu_ed_script_free(&script);
        return CU_EXIT_IO;
    }
    cu_ed_glfw_attach();
    cu_app_clouds_set_async(true);
    cu_app_clouds_set_plan(false); /* every source of the editor bakes without a plan (source_make) */
    cu_gfx_scene gs;
    if ((st = cu_gfx_scene_make(&gs, &doc.scene, cu_app_clouds(), &err))) {
        cu_cli_error("edit", "%s", err.msg);
        cu_gfx_session_end(&sess);
        if (own_jobs) cu_jobs_shutdown();
        cu_edoc_free(&doc);
        cu_ed_script_free(&script);
        return st;
    }
    const cu_cloud_source *src = cu_app_clouds();
    ed_source front = {0}, back = {0};
    source_adopt(&front, gs.clouds_user, &doc);
    gs.clouds_user = NULL; /* the editor owns its sources */

    cu_watch *watch = doc.path[0] ? cu_watch_make(&(cu_watch_desc){0}, &err) : NULL;
    cu_watch_item witem = {0};
    if (watch) witem = cu_watch_add(watch, doc.path, NULL, &err);

    cu_edapp app;
    cu_edapp_init(&app, &doc, w, h);
    cu_ovl ovl = {0};
    ed_stats stats = {0};
    bool want_rebuild = false, was_in_tx = false, tx_rebake = false, front_stale = false;
    double last_apply = 0, last_rebake = 0, last_live = 0, t_prev = cu_wall_seconds(), t_title = 0;
    int script_pos = 0, rc = 0, reloads = 0, reload_waits = 0;
    bool scripted = script_path != NULL;
    if (bench && !script_path && doc.scene.cloud_count > 0) {
        /* the built-in benchmark: gestures on the first cloud, framed */
        if (!bench_script(&script)) {
            cu_cli_error("edit", "--bench: out of memory");
            rc = CU_EXIT_IO;
        }
        scripted = true;
        cu_edoc_select(&doc, 0, false);
        cu_edapp_frame_selection(&app);
        fprintf(stderr, "EDIT: bench: %d gestures on cloud \"%s\" (%d clouds, %d views, %d px)\n", 6,
                doc.scene.clouds[0].name, doc.scene.cloud_count, cu_scene_cloud_bake(&doc.scene, 0).views,
                cu_scene_cloud_bake(&doc.scene, 0).resolution);
    }
    uint64_t shown_revision = doc.revision;
    int frame = 0;
    double wait_since = -1;
    bool wait_said = false;
    for (;; frame++) {
        double now = cu_wall_seconds(), dt = now - t_prev;
        t_prev = now;
        if (dt > 0.25) dt = 0.25;
        cu_ed_event evs[256];
        int n = cu_ed_glfw_poll(evs, 256);
        for (int k = 0; k < n; k++) cu_edapp_event(&app, &evs[k]);
        /* script: this frame's events (held while waiting for bakes) */
        bool waiting = false;
        while (script_pos < script.count && script.items[script_pos].frame <= frame) {
            cu_ed_script_item *it = &script.items[script_pos];
            if (it->kind == CU_SCRIPT_WAIT_BAKES) {
                if (wait_since < 0) wait_since = now;
                if ((back.user || source_pending(&front) > 0 || want_rebuild || front_stale || stats.release_at > 0) &&
                    now - wait_since < 120) {
                    if (now - wait_since > 20 && !wait_said) {
                        /* a test stuck here says on what */
                        wait_said = true;
                        fprintf(stderr, "EDIT: wait_bakes: still waiting after 20 s: back source %s, %d cloud(s) incomplete, "
                                        "rebuild %d, edits not applied %d, bench measurement %d\n",
                                back.user ? "baking" : "none", source_pending(&front), want_rebuild, front_stale,
                                stats.release_at > 0);
                    }
                    waiting = true;
                    break;
                }
                wait_said = false;
                wait_since = -1;
            } else if (it->kind == CU_SCRIPT_WAIT_RELOAD) {
                /* the k-th wait_reload holds the clock until the k-th reload of the file happened
                 * (earlier or now), so the test's rewrite may come before or after it is reached */
                if (wait_since < 0) wait_since = now;
                if (reloads <= reload_waits && now - wait_since < 120) {
                    waiting = true;
                    break;
                }
                if (reloads <= reload_waits) cu_cli_error("edit", "wait_reload: no reload in 120 s");
                reload_waits++;
                wait_since = -1;
            } else if (it->kind == CU_SCRIPT_SCREENSHOT) {
                break; /* taken after this frame is drawn */
            } else {
                cu_edapp_event(&app, &it->ev);
            }
            script_pos++;
        }
        if (waiting) frame--; /* the script's clock stands still */
        cu_edapp_update(&app, dt);
        int fw = w, fh = h;
        cu_window_framebuffer_size(sess.win, &fw, &fh);
        if (fw > 0 && fh > 0) {
            app.width = fw;
            app.height = fh;
        }
        /* hot reload */
        if (watch) {
            cu_watch_event wev[4];
            int nw = cu_watch_poll(watch, wev, 4);
            for (int k = 0; k < nw; k++) {
                if (wev[k].kind != CU_WATCH_CHANGED) continue;
                int changed = 0, dropped = 0;
                cu_error e = {0};
                if (cu_edoc_reload(&doc, &changed, &dropped, &e)) {
                    cu_watch_retry(watch, witem);
                    cu_edapp_status(&app, "reload: %s", e.msg);
                } else if (changed) {
                    reloads++;
                    fprintf(stderr, "EDIT: reloaded %s: %d cloud(s) changed on disk, %d history entries dropped, %d kept\n",
                            doc.path, changed, dropped, doc.cmd_count);
                    cu_edapp_status(&app, "reloaded: %d cloud(s) changed on disk, %d history entr%s dropped", changed,
                                    dropped, dropped == 1 ? "y" : "ies");
                }
            }
        }
        if (app.save_requested) {
            app.save_requested = false;
            cu_error e = {0};
            if (cu_edoc_save(&doc, NULL, &e))
                cu_edapp_status(&app, "save failed: %s", e.msg);
            else
                cu_edapp_status(&app, "saved %s", doc.path);
        }
        /* changes → renderer */
        cu_edoc_change ch[64];
        bool gchg = false, schg = false;
        int nc = cu_edoc_drain_changes(&doc, ch, 64, &gchg, &schg);
        bool rebake = gchg || schg;
        for (int k = 0; k < nc; k++) rebake |= ch[k].rebake;
        if (nc) {
            source_move(&front, &doc);
            source_move(&back, &doc);
        }
        if (gchg) {
            /* sky, terrain light and the clouds' I0 follow the edited sun in this frame */
            cu_gfx_scene_set_sun(&gs, doc.scene.sun.direction, doc.scene.sun.irradiance);
        }
        if (rebake) {
            front_stale = true;
            if (doc.in_tx) {
                tx_rebake = true;
                last_live = now;
            }
        }
        if (was_in_tx && !doc.in_tx && tx_rebake) { /* released: the full-resolution bake starts now */
            tx_rebake = false;
            int si = cu_edoc_selected_index(&doc, 0);
            if (si >= 0) {
                stats.release_at = now;
                /* its final bake: the in-place edit this release makes, or (none to make: the
                 * gesture's last preview edit was already final) the last one made */
                stats.bake_from = front_stale ? -1 : last_rebake;
                stats.shown_full_done = stats.preview_done = false;
                stats.full_seen_at = 0;
                snprintf(stats.cloud, sizeof stats.cloud, "%s", doc.scene.clouds[si].name);
            }
        }
        was_in_tx = doc.in_tx;
        /* the drawn module takes the edit in place. While a gesture runs, a re-baked cloud is not
         * drawn until its preview arrives, so the shape is sent when the mouse rests (0.15 s
         * without a change) or at most every 0.5 s while it keeps moving, and only once the
         * edited clouds show their previous preview (else nothing would be seen at all) */
        if (front_stale && !back.user && !want_rebuild) {
            bool go = !doc.in_tx;
            if (!go && (now - last_live >= 0.15 || now - last_apply >= 0.5)) {
                go = true;
                cu_clouds *fm = cu_clouds_source_module(front.user);
                for (int k = 0; k < doc.sel_count && go; k++) {
                    int si = source_index(&front, doc.sel[k]);
                    cu_clouds_set_info inf = si >= 0 ? cu_clouds_query_set(fm, si) : (cu_clouds_set_info){0};
                    go = si < 0 || inf.t_edit == 0 || inf.state != CU_VIEWS_PENDING;
                    /* a cloud whose last re-bake took over 0.3 s to show anything would mostly be
                     * missing while the mouse moves: it keeps its old picture (the outline shows
                     * the new shape) and is re-baked on release only */
                    if (si >= 0 && inf.t_edit > 0 && inf.t_preview > 0 && inf.t_preview - inf.t_edit > 0.3) go = false;
                }
            }
            if (go) {
                int n_re = source_apply(&front, &doc);
                if (n_re > 0) last_rebake = now;
                if (stats.release_at > 0 && stats.bake_from < 0) stats.bake_from = last_rebake;
                if (n_re < 0) want_rebuild = true; /* a new source (shadow mode, terrain) */
                else if (bench && getenv("CUMULUS_EDIT_DEBUG"))
                    fprintf(stderr, "EDIT: %d cloud(s) re-baked in place%s\n", n_re, doc.in_tx ? " (gesture preview)" : "");
                front_stale = false;
                last_apply = now;
                source_move(&front, &doc);
            }
        }
        if (want_rebuild && !doc.in_tx) {
            source_free(&back);
            if (source_make(&back, &doc)) source_move(&back, &doc);
            if (stats.release_at > 0 && stats.bake_from < 0) stats.bake_from = now; /* the gesture's bake */
            want_rebuild = false;
            front_stale = false;
        }
        /* the view */
        cu_view_desc v = {.fov = app.fov, .near_plane = doc.scene.camera.near_plane,
                          .far_plane = doc.scene.camera.far_plane};
        cu_edapp_view(&app, v.eye, v.look);
        cu_gfx_frame_begin();
        cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
        if (src && src->frame && front.user) f.cloud_count = src->frame(front.user, &v, &f.clouds);
        if (back.user && src && src->frame) {
            const cu_cloud_quad *q;
            src->frame(back.user, &v, &q); /* progresses its bakes */
            /* swap as soon as every cloud of the new source can be drawn (its front views are in;
             * the rest of the ring fills in on screen, nearest baked view standing in) */
            if (source_pending(&back) == 0 || source_drawable(&back)) {
                if (bench) fprintf(stderr, "EDIT: new cloud source (%d clouds) on screen %.3f s after it was made\n",
                                   back.count, now - back.t_made);
                source_free(&front);
                front = back;
                memset(&back, 0, sizeof back);
                f.cloud_count = src->frame(front.user, &v, &f.clouds);
                front_stale = front.revision != doc.revision; /* edits made meanwhile go in place */
            }
        }
        if ((st = cu_renderer_draw((cu_target){0}, app.width, app.height, &f, &err))) {
            cu_cli_error("edit", "%s", err.msg);
            rc = st;
            break;
        }
        /* overlay */
        cu_ovl_clear(&ovl);
        float m[16];
        cu_renderer_view_proj(&v, app.width, app.height, cu_gfx_query_reversed_z(), m);
        double ro[3], rd[3];
        cu_edapp_ray(&app, app.mx, app.my, ro, rd);
        int hover = cu_panel_contains(&app.panel, app.mx, app.my) ? -1 : cu_edoc_pick(&doc, ro, rd, NULL);
        static const float sel_col[4] = {1.0f, 0.82f, 0.1f, 0.95f}, hov_col[4] = {1, 1, 1, 0.45f};
        if (hover >= 0 && !cu_edoc_is_selected(&doc, doc.scene.clouds[hover].name))
            outline_cloud(&ovl, m, v.eye, &doc.scene.clouds[hover], app.width, app.height, hov_col, 1.0f);
        for (int k = 0; k < doc.sel_count; k++) {
            int i = cu_edoc_selected_index(&doc, k);
            if (i >= 0) outline_cloud(&ovl, m, v.eye, &doc.scene.clouds[i], app.width, app.height, sel_col, 2.0f);
        }
        app.panel.view_h = (float)app.height - 30 - app.panel.y; /* above the status bar; scrolls beyond */
        cu_panel_build(&app.panel, &doc);
        cu_panel_draw(&app.panel, &ovl);
        int pend = back.user ? source_pending(&back) : source_pending(&front), vready = 0, vtotal = 0;
        source_progress(back.user ? &back : &front, &vready, &vtotal);
        char line[512];
        static const float bar_bg[4] = {0, 0, 0, 0.6f}, bar_fg[4] = {0.3f, 0.75f, 1.0f, 0.9f},
                           txt[4] = {1, 1, 1, 1}, warn[4] = {1, 0.5f, 0.4f, 1};
        cu_ovl_rect(&ovl, 0, (float)app.height - 24, (float)app.width, 24, bar_bg);
        char prog[64] = "baked";
        if (pend > 0 || back.user) {
            /* ring views baked among all (a re-baked cloud starts again from none) */
            float frac = vtotal > 0 ? (float)vready / (float)vtotal : 0;
            cu_ovl_rect(&ovl, 0, (float)app.height - 4, (float)app.width * frac, 4, bar_fg);
            snprintf(prog, sizeof prog, "%s %d/%d views", doc.in_tx ? "preview bake" : back.user ? "new source" : "baking",
                     vready, vtotal);
        }
        snprintf(line, sizeof line, "%.100s%s | %d clouds, %d selected | %s | %s", doc.path[0] ? doc.path : "(default scene)",
                 doc.dirty ? " *" : "", doc.scene.cloud_count, doc.sel_count, prog, app.status);
        cu_ovl_text(&ovl, 8, (float)app.height - 19, 1.4f, line, app.quit_armed_at > 0 ? warn : txt);
        cu_ovl_gl_draw(&ovl, app.width, app.height);

        bool script_done = scripted && script_pos >= script.count;
        if (script_pos < script.count && script.items[script_pos].kind == CU_SCRIPT_SCREENSHOT &&
            script.items[script_pos].frame <= frame) {
            if (!cu_ovl_gl_screenshot(script.items[script_pos].file, app.width, app.height))
                cu_cli_error("edit", "screenshot %s failed", script.items[script_pos].file);
            script_pos++;
        }
        bool last = app.quit || script_done || (frames && frame + 1 >= frames);
        if (last && shot && !cu_ovl_gl_screenshot(shot, app.width, app.height)) {
            cu_cli_error("edit", "--screenshot: cannot write %s", shot);
            rc = CU_EXIT_IO;
        }
        cu_window_swap(sess.win);
        bench_check(&stats, &front, front_stale || back.user != NULL, cu_wall_seconds(), bench);
        double ft = cu_wall_seconds() - now;
        if (back.user || pend)
            stat_push(&stats.baking, &stats.n_baking, &stats.cap_baking, ft);
        else
            stat_push(&stats.idle, &stats.n_idle, &stats.cap_idle, ft);
        if (cu_wall_seconds() - t_title > 0.25 || doc.revision != shown_revision) {
            char title[400];
            snprintf(title, sizeof title, "cumulus edit — %.150s%s — %s%.1f ms%s%s",
                     doc.path[0] ? doc.path : "default scene", doc.dirty ? " (unsaved)" : "",
                     back.user ? "baking — " : "", 1e3 * ft, app.status[0] ? " — " : "", app.status);
            cu_window_set_title(sess.win, title);
            t_title = cu_wall_seconds();
            shown_revision = doc.revision;
        }
        if (last) break;
    }
    if (save_to) {
        cu_error e = {0};
        if (cu_edoc_save(&doc, save_to, &e)) {
            cu_cli_error("edit", "--save-to: %s", e.msg);
            rc = e.status ? e.status : CU_EXIT_IO;
        }
    }
    if (bench) {
        stat_print("idle", stats.idle, stats.n_idle);
        stat_print("while a bake runs", stats.baking, stats.n_baking);
        times_print("release -> every drawn view full-res", stats.shown_after, stats.n_shown);
        times_print("release -> whole ring full-res", stats.ring_after, stats.n_ring);
        times_print("re-bake start -> first views (cloud not drawn meanwhile)", stats.preview_after, stats.n_preview);
    }
    fprintf(stderr, "EDIT: %d frames, %d commands, %s\n", frame + 1, doc.cmd_count, doc.dirty ? "unsaved changes" : "saved");
    free(stats.idle);
    free(stats.baking);
    cu_ovl_free(&ovl);
    cu_ovl_gl_shutdown();
    source_free(&back);
    source_free(&front);
    if (watch) cu_watch_destroy(watch);
    cu_gfx_scene_destroy(&gs);
    cu_gfx_session_end(&sess);
    if (own_jobs) cu_jobs_shutdown();
    cu_edoc_free(&doc);
    cu_ed_script_free(&script);
    return rc;
}
