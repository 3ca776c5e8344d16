/* cmd_demo.c — the main job: `cumulus` with no arguments (= `cumulus demo`, `make demo`).
 *
 * What a newcomer's first command shows (docs/playthrough.md): the embedded default scene (a valley with
 * cumulus clouds) is baked as the paper's pre-processing step (cu_bake_scene, with a progress bar),
 * then the default flyover script (assets/scripts/flyover.json, embedded at build time) is played
 * headless through the run-time renderer, and OUT (default cumulus-out/) receives:
 *   frames/frame_NNNNN.png   every frame of the flyover
 *   contact_sheet.png        the frames tiled in one picture
 *   index.html               the frames, the bake stage timings beside the paper's Table 1, and
 *                            every check of the flyover with its result
 *   junit.xml, bake/         the checks as JUnit XML; the baked views and manifest.json
 * Headless: it prints where the result is. Exit 0 when the bake and every check passed, 1 when a
 * check failed or could not be measured (the page says which and why), 2 bad flag, 3 I/O/GL.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "app/cli.h"
#include "cloud_bake/bake.h"
#include "core/image.h"
#include "core/util.h"
#include "playthrough/play.h"
#include "playthrough/script.h"
#ifdef CUMULUS_HAVE_GL
#include "app/clouds.h"
#include "platform/platform.h"
#include "playthrough_gl/play_host_gl.h"
#endif

extern const char cu_play_flyover_json[]; /* generated from assets/scripts/flyover.json */

/* ---- progress bar ------------------------------------------------------------------------ */

typedef struct bar {
    const char *label;
    double t0;
    int last_pct;
    bool tty;
} bar;

static void bar_draw(bar *b, int done, int total) {
    if (total <= 0) return;
    int pct = (int)(100.0 * done / total);
    if (!b->tty && pct / 10 == b->last_pct / 10 && done != total) return;
    if (b->tty && pct == b->last_pct && done != total) return;
    b->last_pct = pct;
    char cells[31];
    int fill = (int)(30.0 * done / total);
    for (int i = 0; i < 30; i++) cells[i] = i < fill ? '#' : '.';
    cells[30] = 0;
    fprintf(stderr, "%s%-6s [%s] %3d%%  %d/%d  %.1f s%s", b->tty ? "\r" : "", b->label, cells, pct, done, total,
            cu_wall_seconds() - b->t0, b->tty && done != total ? "" : "\n");
    fflush(stderr);
}

static void bake_progress(void *user, int done, int total) { bar_draw(user, done, total); }

/* ---- contact sheet ------------------------------------------------------------------------- */

typedef struct sheet {
    bar *bar;
    int cols, rows, tw, th;
    uint8_t *px; /* (cols·tw) × (rows·th) RGBA */
} sheet;

__attribute__((unused)) /* unused in a build without GL */
static void on_frame(void *user, int k, int n, double t, const cu_play_frame *f) {
    (void)t;
    sheet *s = user;
    bar_draw(s->bar, k + 1, n);
    if (!s->px || k >= s->cols * s->rows) return;
    int ox = (k % s->cols) * s->tw, oy = (k / s->cols) * s->th, W = s->cols * s->tw;
    /* box filter from the frame onto the tile */
    for (int y = 0; y < s->th; y++)
        for (int x = 0; x < s->tw; x++) {
            int x0 = x * f->width / s->tw, x1 = (x + 1) * f->width / s->tw;
            int y0 = y * f->height / s->th, y1 = (y + 1) * f->height / s->th;
            if (x1 <= x0) x1 = x0 + 1;
            if (y1 <= y0) y1 = y0 + 1;
            unsigned sum[4] = {0, 0, 0, 0}, cnt = 0;
            for (int yy = y0; yy < y1; yy++)
                for (int xx = x0; xx < x1; xx++) {
                    const uint8_t *p = f->rgba8 + 4 * ((size_t)yy * (size_t)f->width + (size_t)xx);
                    for (int c = 0; c < 4; c++) sum[c] += p[c];
                    cnt++;
                }
            uint8_t *o = s->px + 4 * ((size_t)(oy + y) * (size_t)W + (size_t)ox + (size_t)x);
            for (int c = 0; c < 4; c++) o[c] = (uint8_t)((sum[c] + cnt / 2) / cnt);
        }
}

/* ---- index.html ------------------------------------------------------------------------------ */

typedef struct html {
    char *p;
    size_t n, cap;
} html;

static void hput(html *h, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void hput(html *h, const char *fmt, ...) {
    va_list ap;
    for (;;) {
        va_start(ap, fmt);
        int need = vsnprintf(h->p ? h->p + h->n : NULL, h->p ? h->cap - h->n : 0, fmt, ap);
        va_end(ap);
        if (need < 0) return;
        if (h->p && h->n + (size_t)need < h->cap) {
            h->n += (size_t)need;
            return;
        }
        size_t nc = (h->cap + (size_t)need + 1) * 2;
        char *q = realloc(h->p, nc);
        if (!q) return;
        h->p = q;
        h->cap = nc;
    }
}

static void hesc(html *h, const char *s) {
    for (; *s; s++) {
        if (*s == '<') hput(h, "&lt;");
        else if (*s == '>') hput(h, "&gt;");
        else if (*s == '&') hput(h, "&amp;");
        else if (*s == '"') hput(h, "&quot;");
        else hput(h, "%c", *s);
    }
}

static void cpu_name(char *buf, size_t cap) {
    snprintf(buf, cap, "unknown CPU");
    FILE *f = fopen("/proc/cpuinfo", "r");
    if (!f) return;
    char line[512];
    while (fgets(line, sizeof line, f))
        if (!strncmp(line, "model name", 10)) {
            char *c = strchr(line, ':');
            if (c) {
                c++;
                while (*c == ' ') c++;
                c[strcspn(c, "\n")] = 0;
                snprintf(buf, cap, "%s", c);
            }
            break;
        }
    fclose(f);
}

typedef struct demo_info {
    const cu_scene *scene;
    const cu_bake_report *bake;
    double bake_wall;
    const cu_bake_settings *bs;
    const cu_play_report *play;
    const cu_play_script *script;
    const char *renderer;
    int frames;
    bool bake_ok;
    char bake_msg[600];
} demo_info;

static void write_index(const char *out, const demo_info *d, cu_error *err) {
    html h = {0};
    const cu_bake_timings *t = &d->bake->t;
    char cpu[256];
    cpu_name(cpu, sizeof cpu);
    hput(&h, "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>cumulus — the main job</title>\n"
             "<style>body{font:14px/1.4 sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}td.l,th.l{text-align:left}"
             ".pass{color:#070}.fail{color:#b00}.unav{color:#a60}.note{background:#fff4d0;padding:.6em;border:1px solid #e0c060}"
             "img.f{width:320px;margin:2px}</style></head><body>\n");
    hput(&h, "<h1>cumulus — clouds over a valley</h1>\n<p>Heinzleiter, Kurka, Volkert, <i>Real-time Visualization of "
             "Clouds</i> (WSCG 2002): the embedded default scene (%d clouds) baked as the paper's pre-processing step, then "
             "a scripted flyover (%d frames, %dx%d, fixed step %.4g s) drawn headless by the run-time renderer (%s).</p>\n",
         d->scene->cloud_count, d->frames, d->script->width, d->script->height, d->script->step, d->renderer);
    if (d->play && !d->play->clouds_available) {
        hput(&h, "<p class=\"note\"><b>Clouds are not drawn in these frames.</b> ");
        hesc(&h, d->play->clouds_why);
        hput(&h, ". The bake below is real; the frames show sky and terrain only, and every check that needs clouds is "
                 "reported as unavailable, not passed.</p>\n");
    }
    hput(&h, "<h2>Contact sheet</h2>\n<p><a href=\"contact_sheet.png\"><img src=\"contact_sheet.png\" style=\"max-width:100%%\"></a></p>\n");
    if (d->play && d->play->screenshots) {
        hput(&h, "<h2>Key frames</h2>\n<p>");
        for (int i = 0; i < d->play->screenshots && i < 64; i++) {
            hput(&h, "<a href=\"%s\"><img class=\"f\" src=\"%s\" title=\"%s\"></a>", d->play->screenshot_files[i],
                 d->play->screenshot_files[i], d->play->screenshot_files[i]);
        }
        hput(&h, "</p>\n");
    }
    /* bake */
    hput(&h, "<h2>Bake stage timings beside the paper's Table 1</h2>\n");
    if (!d->bake_ok) {
        hput(&h, "<p class=\"fail\">The bake failed: ");
        hesc(&h, d->bake_msg);
        hput(&h, "</p>\n");
    }
    int clouds = d->bake->clouds > 0 ? d->bake->clouds : 1, images = t->images > 0 ? t->images : 1;
    int ell = t->ellipsoids > 0 ? t->ellipsoids : 1;
    bool cached = d->bake->cache_misses == 0 && d->bake->cache_hits > 0;
    hput(&h, "<p>This run: %d clouds, %d ellipsoids, %d images ray cast (%d views + under view + sun transmittance map per "
             "cloud), %d³ voxels on the longest side, %d² pixels, %d scattering orders, %d threads on %s; cache hits %d, "
             "misses %d; wall time %.2f s.%s The paper: one cloud image on an AMD K6-II 400 MHz at 100³ voxels and 256² "
             "pixels. Light stages (pattern, absorption, scattering) are per cloud here (one light field serves all its "
             "views); ray casting is per image.</p>\n",
         d->bake->clouds, t->ellipsoids, t->images, d->bs->views, d->bs->voxels, d->bs->resolution, d->bs->orders,
         d->bake->threads, cpu, d->bake->cache_hits, d->bake->cache_misses, d->bake_wall,
         cached ? " <b>Every cloud came from the cache, so the stage times below are near zero; delete the cache folder "
                  "to measure a bake.</b>" : "");
    double gen = t->generator / ell, pat = t->pattern / clouds, abs_ = t->absorption / clouds, sca = t->scattering / clouds,
           ray = t->raycast / images;
    double one = t->generator / clouds + pat + abs_ + sca + ray;
    hput(&h, "<table><tr><th class=\"l\">stage</th><th>paper (K6-II 400)</th><th>cumulus, this machine</th><th>unit</th>"
             "<th>speed-up</th><th>cumulus total</th></tr>\n");
    struct { const char *name; double paper, ours, total; const char *unit; } rows[] = {
        {"cloud model generator", 18, gen, t->generator, "per ellipsoid"},
        {"reference pattern", 32, pat, t->pattern, "per cloud"},
        {"absorption", 44, abs_, t->absorption, "per cloud"},
        {"scattering", 328, sca, t->scattering, "per cloud"},
        {"ray casting", 334, ray, t->raycast, "per image"},
        {"overall: one image from scratch", 738, one, t->total, "generator + light stages of one cloud + one ray cast"},
    };
    for (size_t i = 0; i < sizeof rows / sizeof rows[0]; i++) {
        char sp[32] = "–";
        if (rows[i].ours > 0) snprintf(sp, sizeof sp, "%.0f×", rows[i].paper / rows[i].ours);
        hput(&h, "<tr><td class=\"l\">%s</td><td>%.0f s</td><td>%.4f s</td><td class=\"l\">%s</td><td>%s</td><td>%.3f s</td></tr>\n",
             rows[i].name, rows[i].paper, rows[i].ours, rows[i].unit, sp, rows[i].total);
    }
    hput(&h, "<tr><td class=\"l\">file output</td><td>–</td><td>%.4f s</td><td class=\"l\">total</td><td>–</td><td>%.3f s</td></tr>\n",
         t->io, t->io);
    hput(&h, "</table>\n<p>Totals are the bake's stage timings summed over the clouds baked (cu_bake_timings of "
             "systems/cloud_bake/bake.h); per-cloud and per-image figures divide them by the clouds and images of this run. "
             "The paper's generator figure (18 s) is per ellipsoid; its row is compared per ellipsoid.</p>\n");
    /* checks */
    hput(&h, "<h2>What was checked</h2>\n");
    if (d->play) {
        char sum[1024];
        cu_play_summary(d->play, sum, sizeof sum);
        hput(&h, "<p>");
        hesc(&h, sum);
        hput(&h, "</p>\n<table><tr><th class=\"l\">check</th><th class=\"l\">kind</th><th class=\"l\">result</th>"
                 "<th class=\"l\">detail</th></tr>\n");
        hput(&h, "<tr><td class=\"l\">bake</td><td class=\"l\">bake</td><td class=\"l %s\">%s</td><td class=\"l\">",
             d->bake_ok ? "pass" : "fail", d->bake_ok ? "passed" : "FAILED");
        if (d->bake_ok) hput(&h, "%d images written or reused, manifest.json written", d->bake->images);
        else hesc(&h, d->bake_msg);
        hput(&h, "</td></tr>\n");
        for (int i = 0; i < d->play->count; i++) {
            const cu_play_item *it = &d->play->items[i];
            const char *cls = it->outcome == CU_PLAY_PASSED ? "pass" : it->outcome == CU_PLAY_FAILED ? "fail" : "unav";
            const char *res = it->outcome == CU_PLAY_PASSED ? "passed" : it->outcome == CU_PLAY_FAILED ? "FAILED" : "unavailable";
            hput(&h, "<tr><td class=\"l\">");
            hesc(&h, it->name);
            hput(&h, "</td><td class=\"l\">%s</td><td class=\"l %s\">%s</td><td class=\"l\">", it->kind, cls, res);
            hesc(&h, it->message);
            hput(&h, "</td></tr>\n");
        }
        hput(&h, "</table>\n");
    } else {
        hput(&h, "<p class=\"fail\">The flyover did not run (see the console).</p>\n");
    }
    hput(&h, "<h2>All frames</h2>\n<p>");
    for (int k = 0; k < d->frames; k++)
        hput(&h, "<a href=\"frames/frame_%05d.png\"><img class=\"f\" loading=\"lazy\" src=\"frames/frame_%05d.png\"></a>", k, k);
    hput(&h, "</p>\n<p>Files: <a href=\"junit.xml\">junit.xml</a> (the checks), <a href=\"bake/manifest.json\">bake/manifest.json</a> "
             "(the baked views).</p>\n</body></html>\n");
    char path[1100];
    snprintf(path, sizeof path, "%s/index.html", out);
    if (h.p) cu_write_file_atomic(path, h.p, h.n, err);
    free(h.p);
}

/* ---- the command ------------------------------------------------------------------------------ */

CU_COMMAND(cmd_demo, "demo", "[--out DIR] [--threads T] [--cache DIR] [--views N] [--resolution PX] [--voxels N]",
           "the main job (also `cumulus` alone): bake the default scene, fly over it, write DIR/index.html") {
    const char *out = "cumulus-out", *cache = NULL;
    int threads = 0, views = 0, res = 0, voxels = 0;
    for (int i = 1; i < argc; i++) {
        int r;
        if ((r = cu_flag_str(argc, argv, &i, "--out", &out)) || (r = cu_flag_str(argc, argv, &i, "--cache", &cache)) ||
            (r = cu_flag_int(argc, argv, &i, "--threads", 1, 64, &threads)) ||
            (r = cu_flag_int(argc, argv, &i, "--views", 1, CU_MAX_VIEWS, &views)) ||
            (r = cu_flag_int(argc, argv, &i, "--resolution", 8, CU_MAX_RESOLUTION, &res)) ||
            (r = cu_flag_int(argc, argv, &i, "--voxels", 4, CU_MAX_VOXELS, &voxels))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        cu_cli_error("demo", "%s: unknown argument", argv[i]);
        return CU_EXIT_INPUT;
    }
    cu_error err = {0};
    char dir[1024], bake_dir[1100], frames_dir[1100], cache_dir[1100];
    if (strlen(out) > 900) {
        cu_cli_error("demo", "--out: path too long");
        return CU_EXIT_INPUT;
    }
    if (cu_cli_check_out("demo", "--out", out, CU_OUT_FOLDER)) return CU_EXIT_INPUT;
    if (cache && cu_cli_check_out("demo", "--cache", cache, CU_OUT_FOLDER)) return CU_EXIT_INPUT;
    snprintf(dir, sizeof dir, "%s", out);
    snprintf(bake_dir, sizeof bake_dir, "%s/bake", out);
    snprintf(frames_dir, sizeof frames_dir, "%s/frames", out);
    snprintf(cache_dir, sizeof cache_dir, "%s", cache ? cache : "");
    if (!cache) snprintf(cache_dir, sizeof cache_dir, "%s/cache", out);
    if (cu_mkdirs(dir, &err) || cu_mkdirs(bake_dir, &err)) {
        cu_cli_error("demo", "%s", err.msg);
        return CU_EXIT_IO;
    }
    cu_scene scene;
    if (cu_scene_load_default(&scene, &err)) {
        cu_cli_error("demo", "%s", err.msg);
        return CU_EXIT_IO;
    }
    cu_play_script script;
    const char *text = cu_play_flyover_json;
    cu_path_policy paths = cu_app_paths();
    if (cu_play_script_load_memory(&script, text, strlen(text), "<flyover script>", "", &paths, &err)) {
        cu_cli_error("demo", "%s", err.msg);
        cu_scene_free(&scene);
        return CU_EXIT_IO;
    }
    fprintf(stderr, "cumulus: the main job — bake the default scene (%d clouds), fly over it, write %s/index.html\n",
            scene.cloud_count, dir);
    /* 1. bake (paper §5–6.1) */
    bar bb = {.label = "bake", .t0 = cu_wall_seconds(), .last_pct = -1, .tty = isatty(2)};
    cu_bake_desc bd = {.scene = &scene, .out_dir = bake_dir, .cache_dir = cache_dir, .threads = threads, .views = views,
                       .resolution = res, .voxels = voxels, .progress = bake_progress, .progress_user = &bb,
                       .generic_loop = cu_app.generic_loop};
    cu_bake_report br;
    memset(&br, 0, sizeof br);
    demo_info info = {.scene = &scene, .bake = &br, .script = &script, .renderer = "none"};
    cu_bake_settings bs = cu_bake_settings_for(&bd, 0);
    info.bs = &bs;
    double b0 = cu_wall_seconds();
    cu_error berr = {0};
    info.bake_ok = cu_bake_scene(&bd, &br, &berr) == 0;
    info.bake_wall = cu_wall_seconds() - b0;
    if (!info.bake_ok) {
        snprintf(info.bake_msg, sizeof info.bake_msg, "%s", berr.msg);
        cu_cli_error("demo", "bake: %s", berr.msg);
    } else {
        fprintf(stderr, "bake: %d images in %.1f s (generator %.2f, pattern %.2f, absorption %.2f, scattering %.2f, ray casting %.2f s; "
                        "cache %d hits, %d misses)\n",
                br.images, info.bake_wall, br.t.generator, br.t.pattern, br.t.absorption, br.t.scattering, br.t.raycast,
                br.cache_hits, br.cache_misses);
    }
    int rc = info.bake_ok ? 0 : CU_EXIT_CHECK;
    /* 2. the flyover (paper §6) */
    cu_play_report pr;
    memset(&pr, 0, sizeof pr);
    bool played = false;
    int W = script.width, H = script.height;
    sheet sh = {.cols = (int)ceil(sqrt((double)script.frames * 9.0 / 16.0 * ((double)W / H))), .tw = 160};
    if (sh.cols < 1) sh.cols = 1;
    sh.rows = (script.frames + sh.cols - 1) / sh.cols;
    sh.th = sh.tw * H / W;
    sh.px = calloc((size_t)sh.cols * (size_t)sh.tw * (size_t)sh.rows * (size_t)sh.th, 4);
#ifdef CUMULUS_HAVE_GL
    /* the cloud source loads matching clouds from a bake folder named by CUMULUS_BAKE_DIR
     * (systems/billboard_gl/cloud_source.h) instead of baking them a second time */
    if (info.bake_ok && !getenv("CUMULUS_BAKE_DIR")) setenv("CUMULUS_BAKE_DIR", bake_dir, 1);
    bar pb = {.label = "frames", .t0 = cu_wall_seconds(), .last_pct = -1, .tty = isatty(2)};
    sh.bar = &pb;
    cu_play_host host;
    cu_play_gl *gl = NULL;
    cu_play_gl_desc gd = {.threads = threads, .clouds = cu_app_clouds(), .gfx = cu_app_gfx_desc()};
    if (cu_play_gl_make(&gd, &host, &gl, &err)) {
        cu_cli_error("demo", "%s", err.msg);
        rc = CU_EXIT_IO;
    } else {
        info.renderer = cu_play_gl_renderer(gl);
        static char renderer[256];
        snprintf(renderer, sizeof renderer, "%s", info.renderer ? info.renderer : "?");
        info.renderer = renderer;
        cu_play_desc pd = {.script = &script, .host = &host, .out_dir = dir, .frames_dir = frames_dir,
                           .on_frame = on_frame, .on_frame_user = &sh};
        cu_status st = cu_play_run(&pd, &pr, &err);
        cu_play_gl_destroy(gl);
        if (st) {
            cu_cli_error("demo", "flyover: %s", err.msg);
            rc = CU_EXIT_IO;
        } else {
            played = true;
            info.frames = pr.frames;
            for (int i = 0; i < pr.count; i++)
                if (pr.items[i].outcome != CU_PLAY_PASSED) fprintf(stderr, "%s\n", pr.items[i].message);
            if (!rc) rc = cu_play_exit_code(&pr);
            char jp[1100];
            snprintf(jp, sizeof jp, "%s/junit.xml", dir);
            if (cu_play_write_junit(&pr, jp, &err)) cu_cli_error("demo", "%s", err.msg);
        }
    }
#else
    cu_cli_error("demo", "this build has no renderer (CUMULUS_GL=OFF): the flyover needs it");
    rc = CU_EXIT_IO;
#endif
    info.play = played ? &pr : NULL;
    if (played && sh.px) {
        char p[1100];
        snprintf(p, sizeof p, "%s/contact_sheet.png", dir);
        if (cu_png_write_rgba8(p, sh.cols * sh.tw, sh.rows * sh.th, 4, sh.px, &err)) cu_cli_error("demo", "%s", err.msg);
    }
    free(sh.px);
    cu_error herr = {0};
    write_index(dir, &info, &herr);
    if (herr.status) {
        cu_cli_error("demo", "%s", herr.msg);
        rc = CU_EXIT_IO;
    }
    if (played) {
        char sum[1024];
        cu_play_summary(&pr, sum, sizeof sum);
        printf("%s\n", sum);
    }
    printf("cumulus: the result is in %s/index.html (frames in %s/, contact sheet %s/contact_sheet.png)\n", dir, frames_dir, dir);
#ifdef CUMULUS_HAVE_GL
    if (cu_platform_has_display()) printf("cumulus: a display is available: `cumulus view` opens the walkthrough\n");
#endif
    cu_play_report_free(&pr);
    cu_play_script_free(&script);
    cu_scene_free(&scene);
    return rc;
}
