/* cmd_edit.c — `cumulus edit [SCENE]`: the cloud editor's window (issue 9, SPEC §6).
 *
 * The run-time renderer (app/gfx_scene.h session + the cloud runtime as the cloud source) draws
 * the scene; the editor core (editor/) owns the document, commands and input handling; the
 * overlay (editor/overlay.h, drawn by editor/gl_overlay.c after the frame) shows the property
 * panel, the selection outline (the selected clouds' ellipsoids projected with the renderer's
 * own matrix, cu_renderer_view_proj), the status line and the bake progress bar.
 *
 * Bakes: the window starts engine/jobs itself, so cloud sources never own the workers and two can
 * live at once: the *front* source is drawn, a *back* source bakes the edited scene in the
 * background (cu_clouds_source_make, async) and replaces the front once every view is in (so the
 * old picture stays until the new one is complete: nothing blinks). While a rotate/scale gesture
 * runs, the back source bakes at preview settings (8 views, 64 px, 32 voxels, at most every
 * 0.3 s); on release a full-resolution bake follows. A move needs no bake at all: the entities'
 * Cloud centres are rewritten in place (both sources) the same frame.
 *
 * Tests: --script FILE replays frame-stamped events (editor/input_script.h), --screenshot FILE
 * writes the last frame with the overlay, --save-to FILE saves at the end; --frames N quits after
 * N frames. Figures: with --bench the editor prints release → full-resolution-on-screen times and
 * frame times (idle / while a bake runs) on stderr.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"
#include "app/gfx_scene.h"
#include "assets/watch.h"
#include "billboard/cloud_source.h"
#include "core/util.h"
#include "editor/controller.h"
#include "editor/editor.h"
#include "editor/glfw_input.h"
#include "editor/input_script.h"
#include "editor/overlay.h"
#include "jobs/jobs.h"

typedef struct ed_source {
    void *user;                 /* cloud source state; NULL = none */
    char (*names)[CU_NAME_MAX]; /* scene cloud index → name at make time */
    int count;
    bool preview;
    uint64_t revision;          /* document revision it was made from */
    double t_made;
} ed_source;

static void source_free(ed_source *s) {
    const cu_cloud_source *src = cu_gfx_cloud_source();
    if (s->user && src && src->destroy) src->destroy(s->user);
    free(s->names);
    memset(s, 0, sizeof *s);
}

static bool source_make(ed_source *s, const cu_edoc *d, bool preview) {
    memset(s, 0, sizeof *s);
    cu_clouds_source_desc sd = {.async = true};
    if (preview) {
        sd.views = 8;
        sd.resolution = 64;
        sd.voxels = 32;
    }
    cu_error err = {0};
    if (cu_clouds_source_make(&d->scene, &sd, &s->user, &err)) {
        fprintf(stderr, "cumulus edit: bake: %s\n", err.msg);
        return false;
    }
    s->count = d->scene.cloud_count;
    s->names = calloc((size_t)(s->count ? s->count : 1), sizeof *s->names);
    for (int i = 0; s->names && i < s->count; i++) snprintf(s->names[i], CU_NAME_MAX, "%s", d->scene.clouds[i].name);
    s->preview = preview;
    s->revision = d->revision;
    s->t_made = cu_now();
    return true;
}

static void source_adopt(ed_source *s, void *user, const cu_edoc *d) {
    memset(s, 0, sizeof *s);
    s->user = user;
    s->count = d->scene.cloud_count;
    s->names = calloc((size_t)(s->count ? s->count : 1), sizeof *s->names);
    for (int i = 0; s->names && i < s->count; i++) snprintf(s->names[i], CU_NAME_MAX, "%s", d->scene.clouds[i].name);
    s->revision = d->revision;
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
    const cu_cloud_source *src = cu_gfx_cloud_source();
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
    double release_at;          /* commit time of the last gesture that needs a bake */
    double full_after[64];      /* release → every full-res view on screen, seconds */
    double first_after[64];     /* release → the new full-res bake drawn (front views in) */
    int n_full, n_first;
    double complete_from;       /* release time of the bake now drawn but not complete */
} ed_stats;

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
    if (script_path && cu_ed_script_load(&script, script_path, &err)) {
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
    st = cu_gfx_session_begin_window(&sess, &(cu_window_desc){.width = w, .height = h, .title = "cumulus edit"}, NULL,
                                     &err);
    if (st) {
        cu_cli_error("edit", "%s", err.msg);
        if (own_jobs) cu_jobs_shutdown();
        cu_edoc_free(&doc);
        cu_ed_script_free(&script);
        return CU_EXIT_IO;
    }
    cu_ed_glfw_attach();
    cu_clouds_source_set_async(true);
    cu_gfx_scene gs;
    if ((st = cu_gfx_scene_make(&gs, &doc.scene, &err))) {
        cu_cli_error("edit", "%s", err.msg);
        cu_gfx_session_end(&sess);
        if (own_jobs) cu_jobs_shutdown();
        cu_edoc_free(&doc);
        cu_ed_script_free(&script);
        return st;
    }
    const cu_cloud_source *src = cu_gfx_cloud_source();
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
    bool want_full = false, want_rebuild = false, was_in_tx = false, tx_rebake = false;
    double last_preview = 0, t_prev = cu_now(), t_title = 0;
    int script_pos = 0, rc = 0;
    uint64_t shown_revision = doc.revision;
    int frame = 0;
    double wait_since = -1;
    for (;; frame++) {
        double now = cu_now(), dt = now - t_prev;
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
                if ((back.user || source_pending(&front) > 0 || want_rebuild) && now - wait_since < 300) {
                    waiting = true;
                    break;
                }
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
            for (int a = 0; a < 3; a++) gs.sun[a] = doc.scene.sun.direction[a];
            cu_gfx_sky_params(cu_v3_from(doc.scene.sun.direction), &gs.sky);
        }
        if (rebake) {
            want_rebuild = true;
            if (doc.in_tx) tx_rebake = true;
            else stats.release_at = now;
        }
        if (was_in_tx && !doc.in_tx && tx_rebake) { /* released: the full bake starts now */
            stats.release_at = now;
            want_rebuild = true;
            tx_rebake = false;
        }
        was_in_tx = doc.in_tx;
        if (want_rebuild && !doc.in_tx) want_full = true;
        if (want_rebuild) {
            bool preview = doc.in_tx;
            if (!preview || now - last_preview > 0.3) {
                source_free(&back);
                if (source_make(&back, &doc, preview)) {
                    source_move(&back, &doc);
                    if (preview) last_preview = now;
                    else want_full = false;
                }
                want_rebuild = false;
            }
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
            /* swap as soon as every cloud of the new bake can be drawn (its front views are in;
             * the rest of the ring fills in on screen, nearest baked view standing in) */
            if (source_pending(&back) == 0 || source_drawable(&back)) {
                bool was_preview = back.preview;
                if (bench && getenv("CUMULUS_EDIT_DEBUG")) {
                    cu_clouds *bm = cu_clouds_source_module(back.user);
                    cu_clouds_components bc = cu_clouds_query_components(bm);
                    cu_iter bi = cu_query_iter(cu_clouds_source_world(back.user), &(cu_query_desc){.with = {bc.views}});
                    while (cu_iter_next(&bi))
                        for (int k = 0; k < bi.count; k++) {
                            const cu_cloud_views_c *bv = cu_iter_column(&bi, 0);
                            fprintf(stderr, "EDIT: swap %s bake %.3f s after make: state %d, %d/%d ring views\n",
                                    was_preview ? "preview" : "full", now - back.t_made, bv[k].state, bv[k].ready,
                                    bv[k].total);
                        }
                }
                source_free(&front);
                front = back;
                memset(&back, 0, sizeof back);
                f.cloud_count = src->frame(front.user, &v, &f.clouds);
                if (!was_preview && stats.release_at > 0) {
                    if (stats.n_first < 64) stats.first_after[stats.n_first++] = now - stats.release_at;
                    if (bench)
                        fprintf(stderr, "EDIT: first full-resolution views on screen %.3f s after release\n",
                                now - stats.release_at);
                    stats.complete_from = stats.release_at;
                    stats.release_at = 0;
                }
                if (was_preview && !doc.in_tx) want_rebuild = true; /* the full bake follows */
            }
        }
        if (back.user) stats.complete_from = 0; /* superseded by a newer bake */
        if (stats.complete_from > 0 && source_pending(&front) == 0) {
            if (stats.n_full < 64) stats.full_after[stats.n_full++] = now - stats.complete_from;
            if (bench)
                fprintf(stderr, "EDIT: full-resolution billboards (every view) on screen %.3f s after release\n",
                        now - stats.complete_from);
            stats.complete_from = 0;
        }
        if (want_full && !back.user) want_rebuild = true;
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
        cu_panel_build(&app.panel, &doc);
        cu_panel_draw(&app.panel, &ovl);
        int pend = back.user ? source_pending(&back) : source_pending(&front);
        char line[512];
        static const float bar_bg[4] = {0, 0, 0, 0.6f}, bar_fg[4] = {0.3f, 0.75f, 1.0f, 0.9f},
                           txt[4] = {1, 1, 1, 1}, warn[4] = {1, 0.5f, 0.4f, 1};
        cu_ovl_rect(&ovl, 0, (float)app.height - 24, (float)app.width, 24, bar_bg);
        if (pend > 0 || back.user) {
            int total = doc.scene.cloud_count > 0 ? doc.scene.cloud_count : 1;
            float frac = 1.0f - (float)pend / (float)total;
            cu_ovl_rect(&ovl, 0, (float)app.height - 4, (float)app.width * (frac < 0 ? 0 : frac), 4, bar_fg);
        }
        snprintf(line, sizeof line, "%.100s%s | %d clouds, %d selected | %s%s | %s", doc.path[0] ? doc.path : "(default scene)",
                 doc.dirty ? " *" : "", doc.scene.cloud_count, doc.sel_count,
                 back.user ? (back.preview ? "preview bake" : "baking") : pend ? "baking" : "baked",
                 back.user || pend ? "" : "", app.status);
        cu_ovl_text(&ovl, 8, (float)app.height - 19, 1.4f, line, app.quit_armed_at > 0 ? warn : txt);
        cu_ovl_gl_draw(&ovl, app.width, app.height);

        bool script_done = script_path && script_pos >= script.count;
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
        double ft = cu_now() - now;
        if (back.user || pend)
            stat_push(&stats.baking, &stats.n_baking, &stats.cap_baking, ft);
        else
            stat_push(&stats.idle, &stats.n_idle, &stats.cap_idle, ft);
        if (cu_now() - t_title > 0.25 || doc.revision != shown_revision) {
            char title[400];
            snprintf(title, sizeof title, "cumulus edit — %.150s%s — %s%.1f ms%s%s",
                     doc.path[0] ? doc.path : "default scene", doc.dirty ? " (unsaved)" : "",
                     back.user ? "baking — " : "", 1e3 * ft, app.status[0] ? " — " : "", app.status);
            cu_window_set_title(sess.win, title);
            t_title = cu_now();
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
        for (int k = 0; k < stats.n_first; k++)
            fprintf(stderr, "EDIT: release -> first full-res views #%d: %.3f s\n", k, stats.first_after[k]);
        for (int k = 0; k < stats.n_full; k++) fprintf(stderr, "EDIT: release -> full-res #%d: %.3f s\n", k, stats.full_after[k]);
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
