/* play.c — the playthrough runner (play.h): fixed-step loop, assertions, image metrics. */
#include "playthrough/play.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/cmath.h"
#include "core/util.h"

double cu_play_image_mae(const uint8_t *a, const uint8_t *b, int w, int h) {
    double s = 0;
    size_t n = (size_t)w * (size_t)h;
    for (size_t i = 0; i < n; i++)
        for (int c = 0; c < 3; c++) s += abs((int)a[4 * i + (size_t)c] - (int)b[4 * i + (size_t)c]);
    return n ? s / (255.0 * 3.0 * (double)n) : 0;
}

double cu_play_image_psnr(const uint8_t *a, const uint8_t *b, int w, int h) {
    double s = 0;
    size_t n = (size_t)w * (size_t)h;
    for (size_t i = 0; i < n; i++)
        for (int c = 0; c < 3; c++) {
            double d = ((int)a[4 * i + (size_t)c] - (int)b[4 * i + (size_t)c]) / 255.0;
            s += d * d;
        }
    double mse = n ? s / (3.0 * (double)n) : 0;
    return mse > 0 ? 10.0 * log10(1.0 / mse) : INFINITY;
}

static double clamp01(float v) { return v < 0 ? 0 : (v > 1 ? 1 : v); }

double cu_play_cloud_change(const cu_image *a, const cu_image *b, long *pixels) {
    long n = 0;
    double s = 0;
    if (a->width == b->width && a->height == b->height && a->rgba && b->rgba) {
        size_t np = (size_t)a->width * (size_t)a->height;
        for (size_t i = 0; i < np; i++) {
            const float *p = a->rgba + 4 * i, *q = b->rgba + 4 * i;
            if (!(p[3] > 1.0f / 255.0f || q[3] > 1.0f / 255.0f)) continue;
            double d = 0;
            for (int c = 0; c < 4; c++) d += fabs(clamp01(p[c]) - clamp01(q[c]));
            s += d / 4.0;
            n++;
        }
    }
    if (pixels) *pixels = n;
    /* a floor of 2% of the frame: a cloud that has nearly left the picture is all edge, and its
     * few remaining pixels would otherwise weigh as much as a whole cloud */
    double floor_px = 0.02 * (double)a->width * (double)a->height;
    double den = (double)n > floor_px ? (double)n : floor_px;
    return n && den > 0 ? s / den : 0;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Running state of one assertion. */
typedef struct track {
    bool done;
    /* no_popping */
    double *changes, *times; /* per moving pair: change and the time of its second frame */
    int nchanges, cap;
    double max_change, max_t;
    long cloud_pixels_seen;
    /* frame_time */
    double sum, max, max_t_frame;
    int n;
    /* a metric in every frame: frames measured, frames where it did not hold, the worst value */
    int mframes, mfails;
    double mworst, mworst_t, mfirst_fail_t;
    bool munknown;
    bool unavailable;
    char why[256];
} track;

static void item_init(cu_play_item *it, const cu_play_step *st) {
    memset(it, 0, sizeof *it);
    it->step = st->index;
    snprintf(it->name, sizeof it->name, "%s", st->name);
    snprintf(it->kind, sizeof it->kind, "%s", cu_play_step_kind_name(st->kind));
    snprintf(it->where, sizeof it->where, "%s", st->where);
}

static void verdict(cu_play_item *it, cu_play_outcome o, double measured, double threshold, double t, const char *fmt, ...)
    __attribute__((format(printf, 6, 7)));
static void verdict(cu_play_item *it, cu_play_outcome o, double measured, double threshold, double t, const char *fmt, ...) {
    char what[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    it->outcome = o;
    it->measured = measured;
    it->threshold = threshold;
    it->at_t = t;
    snprintf(it->message, sizeof it->message, "step '%s' (%s) at %.200s, t=%.3f s: %s%.400s", it->name, it->kind, it->where, t,
             o == CU_PLAY_PASSED ? "" : (o == CU_PLAY_FAILED ? "FAILED: " : "UNAVAILABLE: "), what);
}

typedef struct runner {
    const cu_play_desc *d;
    const cu_play_script *s;
    const cu_play_host *h;
    cu_play_report *r;
    cu_scene scene;     /* the runner's own copy, kept in step with the host (camera orbit, names) */
    bool scene_has_clouds;
    track *tracks;
    cu_play_frame cur, prev;
    bool have_prev, prev_moved_ok;
    double prev_eye[3], prev_look[3];
    bool prev_had_clouds;
    cu_error *err;
    char *csv;          /* frames.csv: one row per frame (diagnosis of a pop) */
    size_t csv_len, csv_cap;
    int preloaded;      /* steps 0..preloaded-1 (sun, bake_setting at t = 0) are in the loaded scene */
} runner;

static void csv_row(runner *R, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void csv_row(runner *R, const char *fmt, ...) {
    char line[512];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    if (n <= 0) return;
    if ((size_t)n >= sizeof line) n = (int)sizeof line - 1;
    if (R->csv_len + (size_t)n + 1 > R->csv_cap) {
        size_t nc = (R->csv_cap + (size_t)n + 1) * 2;
        char *q = realloc(R->csv, nc);
        if (!q) return;
        R->csv = q;
        R->csv_cap = nc;
    }
    memcpy(R->csv + R->csv_len, line, (size_t)n);
    R->csv_len += (size_t)n;
    R->csv[R->csv_len] = 0;
}

static bool needs_clouds_layer(const runner *R, double t) {
    for (int i = 0; i < R->s->step_count; i++) {
        const cu_play_step *st = &R->s->steps[i];
        if (st->kind == CU_PLAY_ASSERT_NO_POP && !st->whole_frame && t >= st->t - 1e-9 && t <= st->until + R->s->step + 1e-9)
            return true;
        if (st->kind == CU_PLAY_ASSERT_METRIC && st->every_frame && t >= st->t - 1e-9 && t <= st->until + 1e-9) return true;
    }
    return false;
}

static bool clouds_missing(runner *R, char *why, size_t cap) {
    if (R->r->clouds_available) return false;
    snprintf(why, cap, "clouds not available: %s", R->r->clouds_why);
    return true;
}

static cu_status write_png(const char *dir, const char *name, const cu_play_frame *f, cu_error *err) {
    char path[1400];
    cu_path_join(path, sizeof path, dir, name);
    return cu_png_write_rgba8(path, f->width, f->height, 4, f->rgba8, err);
}

/* Read a golden PNG as 8-bit straight sRGB (through core/image.h's decode/encode pair). */
static cu_status read_golden(const char *path, int *w, int *h, uint8_t **px, cu_error *err) {
    cu_image img = {0};
    cu_status st = cu_image_read_png(&img, path, err);
    if (st) return st;
    *w = img.width;
    *h = img.height;
    *px = malloc((size_t)img.width * (size_t)img.height * 4);
    if (!*px) {
        cu_image_free(&img);
        cu_error_set(err, CU_EXIT_IO, "out of memory");
        return CU_EXIT_IO;
    }
    cu_image_to_rgba8(&img, *px);
    cu_image_free(&img);
    return 0;
}

static void check_image(runner *R, const cu_play_step *st, cu_play_item *it, double t) {
    char why[300];
    if (R->scene_has_clouds && clouds_missing(R, why, sizeof why)) {
        verdict(it, CU_PLAY_UNAVAILABLE, NAN, st->tolerance, t,
                "the golden %s shows clouds and this run draws none (%s)", st->file, why);
        return;
    }
    if (R->d->update_goldens) {
        char dir[1024];
        snprintf(dir, sizeof dir, "%s", st->golden);
        char *sl = strrchr(dir, '/');
        if (sl) *sl = 0;
        cu_error e = {0};
        if ((sl && cu_mkdirs(dir, &e)) ||
            cu_png_write_rgba8(st->golden, R->cur.width, R->cur.height, 4, R->cur.rgba8, &e)) {
            verdict(it, CU_PLAY_FAILED, NAN, st->tolerance, t, "cannot write the golden: %s", e.msg);
            return;
        }
        verdict(it, CU_PLAY_PASSED, 0, st->tolerance, t, "golden %s written (--update-goldens)", st->golden);
        return;
    }
    int w = 0, h = 0;
    uint8_t *g = NULL;
    cu_error e = {0};
    if (read_golden(st->golden, &w, &h, &g, &e)) {
        verdict(it, CU_PLAY_FAILED, NAN, st->tolerance, t, "cannot read the golden %s (%s); run with --update-goldens to make it",
                st->golden, e.msg);
        return;
    }
    if (w != R->cur.width || h != R->cur.height) {
        verdict(it, CU_PLAY_FAILED, NAN, st->tolerance, t, "golden %s is %dx%d, the frame is %dx%d", st->golden, w, h,
                R->cur.width, R->cur.height);
        free(g);
        return;
    }
    bool psnr = !strcmp(st->metric, "psnr");
    double m = psnr ? cu_play_image_psnr(R->cur.rgba8, g, w, h) : cu_play_image_mae(R->cur.rgba8, g, w, h);
    free(g);
    bool ok = psnr ? m >= st->tolerance : m <= st->tolerance;
    if (psnr)
        verdict(it, ok ? CU_PLAY_PASSED : CU_PLAY_FAILED, m, st->tolerance, t, "expected PSNR >= %.2f dB against %s, measured %.2f dB",
                st->tolerance, st->golden, m);
    else
        verdict(it, ok ? CU_PLAY_PASSED : CU_PLAY_FAILED, m, st->tolerance, t,
                "expected mean abs difference <= %.5f against %s, measured %.5f", st->tolerance, st->golden, m);
}

static void check_point(runner *R, const cu_play_step *st, cu_play_item *it, double t) {
    char why[300];
    switch (st->kind) {
    case CU_PLAY_ASSERT_IMAGE:
        check_image(R, st, it, t);
        break;
    case CU_PLAY_ASSERT_BAKES: {
        if (R->scene_has_clouds && clouds_missing(R, why, sizeof why)) {
            verdict(it, CU_PLAY_UNAVAILABLE, NAN, 0, t, "expected no pending bake; %s", why);
            break;
        }
        int p = R->h->bakes_pending ? R->h->bakes_pending(R->h->user) : -1;
        if (p < 0) verdict(it, CU_PLAY_UNAVAILABLE, NAN, 0, t, "expected no pending bake; the host cannot count its bakes");
        else verdict(it, p == 0 ? CU_PLAY_PASSED : CU_PLAY_FAILED, p, 0, t, "expected 0 pending bakes, measured %d", p);
        break;
    }
    case CU_PLAY_ASSERT_METRIC: {
        double v = NAN;
        int q = R->h->metric ? R->h->metric(R->h->user, st->metric, &v) : CU_PLAY_METRIC_UNKNOWN;
        if (q == CU_PLAY_METRIC_UNKNOWN) {
            verdict(it, CU_PLAY_FAILED, NAN, st->tolerance, t, "the host (%s) has no metric \"%s\"", R->h->name ? R->h->name : "?",
                    st->metric);
        } else if (q == CU_PLAY_METRIC_UNAVAILABLE) {
            if (!clouds_missing(R, why, sizeof why)) snprintf(why, sizeof why, "the host cannot measure it now");
            verdict(it, CU_PLAY_UNAVAILABLE, NAN, st->tolerance, t, "expected %s %s %g; %s", st->metric,
                    cu_play_cmp_name(st->cmp), st->tolerance, why);
        } else {
            bool ok = cu_play_cmp_holds(st->cmp, v, st->tolerance, st->eq_tol);
            verdict(it, ok ? CU_PLAY_PASSED : CU_PLAY_FAILED, v, st->tolerance, t, "expected %s %s %g, measured %.6g",
                    st->metric, cu_play_cmp_name(st->cmp), st->tolerance, v);
        }
        break;
    }
    default:
        break;
    }
}

static cu_status track_push(track *k, double v, double t) {
    if (k->nchanges == k->cap) {
        int nc = k->cap ? 2 * k->cap : 64;
        double *n = realloc(k->changes, (size_t)nc * sizeof *n);
        if (!n) return CU_EXIT_IO;
        k->changes = n;
        double *m = realloc(k->times, (size_t)nc * sizeof *m);
        if (!m) return CU_EXIT_IO;
        k->times = m;
        k->cap = nc;
    }
    k->changes[k->nchanges] = v;
    k->times[k->nchanges] = t;
    k->nchanges++;
    return 0;
}

/* Spike ratio of pair i: its change over the median of up to 4 neighbouring pairs (i±1, i±2). A
 * pop is a discontinuity; steady motion, even fast or accelerating, changes neighbouring pairs
 * alike. The median is floored at 1e-4 so pairs next to empty frames do not divide by zero. */
static double spike_ratio(const track *k, int i) {
    double nb[4];
    int n = 0;
    for (int j = i - 2; j <= i + 2; j++)
        if (j != i && j >= 0 && j < k->nchanges) nb[n++] = k->changes[j];
    if (!n) return 1;
    qsort(nb, (size_t)n, sizeof nb[0], cmp_double);
    double med = n % 2 ? nb[n / 2] : 0.5 * (nb[n / 2 - 1] + nb[n / 2]);
    if (med < 1e-4) med = 1e-4;
    return k->changes[i] / med;
}

static void finish_interval(runner *R, const cu_play_step *st, track *k, cu_play_item *it) {
    if (st->kind == CU_PLAY_ASSERT_METRIC) { /* in every frame of [t, until] */
        if (k->munknown) {
            verdict(it, CU_PLAY_FAILED, NAN, st->tolerance, st->t, "the host (%s) has no metric \"%s\"",
                    R->h->name ? R->h->name : "?", st->metric);
        } else if (k->unavailable) {
            verdict(it, CU_PLAY_UNAVAILABLE, NAN, st->tolerance, st->t, "expected %s %s %g in every frame of [%g, %g] s; %s",
                    st->metric, cu_play_cmp_name(st->cmp), st->tolerance, st->t, st->until, k->why);
        } else if (k->mframes == 0) {
            verdict(it, CU_PLAY_FAILED, NAN, st->tolerance, st->t, "no frame fell in [%g, %g] s", st->t, st->until);
        } else if (k->mfails) {
            verdict(it, CU_PLAY_FAILED, k->mworst, st->tolerance, k->mfirst_fail_t,
                    "expected %s %s %g in every frame of [%g, %g] s: %d of %d frames did not hold (first at %g s), the "
                    "worst %.6g at %g s", st->metric, cu_play_cmp_name(st->cmp), st->tolerance, st->t, st->until, k->mfails,
                    k->mframes, k->mfirst_fail_t, k->mworst, k->mworst_t);
        } else {
            verdict(it, CU_PLAY_PASSED, k->mworst, st->tolerance, k->mworst_t,
                    "expected %s %s %g in every frame of [%g, %g] s: held in all %d, the worst %.6g at %g s", st->metric,
                    cu_play_cmp_name(st->cmp), st->tolerance, st->t, st->until, k->mframes, k->mworst, k->mworst_t);
        }
        return;
    }
    if (st->kind == CU_PLAY_ASSERT_FRAME) {
        double v = k->n ? (st->mean ? k->sum / k->n : k->max) : NAN;
        if (!k->n) {
            verdict(it, CU_PLAY_FAILED, NAN, st->budget_ms, st->t, "no frame fell in [%g, %g] s", st->t, st->until);
            return;
        }
        verdict(it, v <= st->budget_ms ? CU_PLAY_PASSED : CU_PLAY_FAILED, v, st->budget_ms, st->mean ? st->until : k->max_t_frame,
                "expected %s %s frame time <= %.3f ms over %d frames, measured %.3f ms", st->mean ? "mean" : "largest",
                st->wall ? "wall" : "CPU", st->budget_ms, k->n, v);
        return;
    }
    /* no_popping */
    if (k->unavailable) {
        verdict(it, CU_PLAY_UNAVAILABLE, NAN, st->max_change, st->t, "expected no popping of cloud pixels in [%g, %g] s; %s",
                st->t, st->until, k->why);
        return;
    }
    if (k->nchanges == 0) {
        verdict(it, CU_PLAY_FAILED, NAN, st->max_change, st->t,
                "no frame pair with a moving camera in [%g, %g] s: nothing was checked", st->t, st->until);
        return;
    }
    if (!st->whole_frame && k->cloud_pixels_seen == 0) {
        verdict(it, CU_PLAY_FAILED, NAN, st->max_change, st->t,
                "no cloud pixel in any frame of [%g, %g] s: nothing was checked (is the cloud in view?)", st->t, st->until);
        return;
    }
    double ratio = 0, ratio_t = 0, median = 0;
    for (int i = 0; i < k->nchanges; i++) {
        double q = spike_ratio(k, i);
        if (q > ratio) {
            ratio = q;
            ratio_t = k->times[i];
        }
    }
    double *sorted = malloc((size_t)k->nchanges * sizeof *sorted);
    if (sorted) {
        memcpy(sorted, k->changes, (size_t)k->nchanges * sizeof *sorted);
        qsort(sorted, (size_t)k->nchanges, sizeof *sorted, cmp_double);
        median = sorted[k->nchanges / 2];
        free(sorted);
    }
    bool ok_c = st->max_change <= 0 || k->max_change <= st->max_change;
    bool ok_r = st->max_ratio <= 0 || ratio <= st->max_ratio;
    char exp[160] = "";
    if (st->max_change > 0 && st->max_ratio > 0)
        snprintf(exp, sizeof exp, "largest change <= %.5f and spike ratio <= %.2f", st->max_change, st->max_ratio);
    else if (st->max_change > 0) snprintf(exp, sizeof exp, "largest change <= %.5f", st->max_change);
    else snprintf(exp, sizeof exp, "spike ratio <= %.2f", st->max_ratio);
    /* the time reported is that of the failing criterion (the change first) */
    double at = !ok_c || ok_r ? k->max_t : ratio_t;
    verdict(it, ok_c && ok_r ? CU_PLAY_PASSED : CU_PLAY_FAILED, !ok_c || ok_r ? k->max_change : ratio,
            !ok_c || ok_r ? st->max_change : st->max_ratio, at,
            "expected %s of %s between frames (%d moving pairs in [%g, %g] s), measured largest change %.5f between "
            "t=%.3f and t=%.3f s (median %.5f), largest spike ratio %.2f between t=%.3f and t=%.3f s (change / median "
            "of the neighbouring pairs)",
            exp, st->whole_frame ? "the frame" : "cloud pixels", k->nchanges, st->t, st->until, k->max_change,
            k->max_t - R->s->step, k->max_t, median, ratio, ratio_t - R->s->step, ratio_t);
}

static cu_status frame_alloc(cu_play_frame *f, int w, int h) {
    memset(f, 0, sizeof *f);
    f->width = w;
    f->height = h;
    f->rgba8 = calloc((size_t)w * (size_t)h, 4);
    if (!f->rgba8 || cu_image_alloc(&f->clouds, w, h)) {
        free(f->rgba8);
        f->rgba8 = NULL;
        return CU_EXIT_IO;
    }
    return 0;
}

static void frame_free(cu_play_frame *f) {
    free(f->rgba8);
    cu_image_free(&f->clouds);
    memset(f, 0, sizeof *f);
}

static cu_status wait_bakes(runner *R, const cu_play_step *st, cu_play_item *it, bool *have_item, double t) {
    char why[300];
    *have_item = false;
    if (!R->scene_has_clouds) return 0;
    if (clouds_missing(R, why, sizeof why) || !R->h->bakes_pending || R->h->bakes_pending(R->h->user) < 0) {
        item_init(it, st);
        *have_item = true;
        verdict(it, CU_PLAY_UNAVAILABLE, NAN, st->timeout, t, "cannot wait for bakes: %s",
                R->r->clouds_available ? "the host cannot count its bakes" : why);
        return 0;
    }
    double t0 = cu_wall_seconds();
    int p;
    while ((p = R->h->bakes_pending(R->h->user)) > 0) {
        if (cu_wall_seconds() - t0 > st->timeout) {
            item_init(it, st);
            *have_item = true;
            verdict(it, CU_PLAY_FAILED, p, st->timeout, t, "expected every bake done within %.1f s, %d still pending", st->timeout, p);
            return 0;
        }
        cu_status rc = R->h->step(R->h->user, 0, R->err);
        if (rc) return rc;
        struct timespec ts = {0, 2000000};
        nanosleep(&ts, NULL);
    }
    return 0;
}

static cu_status push_item(cu_play_report *r, const cu_play_item *it) {
    cu_play_item *n = realloc(r->items, (size_t)(r->count + 1) * sizeof *n);
    if (!n) return CU_EXIT_IO;
    r->items = n;
    r->items[r->count++] = *it;
    return 0;
}

static bool script_adds_clouds(const cu_play_script *s) {
    for (int i = 0; i < s->step_count; i++)
        if (s->steps[i].kind == CU_PLAY_ADD_CLOUD) return true;
    return false;
}

/* Start the steps due at time t, in order (*next: the first step not started yet): actions change
 * the world before this frame is drawn, a wait for bakes waits here. Point assertions and
 * screenshots look at the frame once it is drawn (point_steps). */
static cu_status start_due_steps(runner *R, double t, int *next) {
    const cu_play_script *s = R->s;
    const cu_play_host *h = R->h;
    cu_status rc;
    while (*next < s->step_count && s->steps[*next].t <= t + 1e-9) {
        const cu_play_step *st = &s->steps[*next];
        if (*next < R->preloaded) { /* already in the scene the host was made with */
            (*next)++;
            continue;
        }
        if (st->kind <= CU_PLAY_BAKE_SETTING) {
            if ((rc = cu_play_apply_action(&R->scene, s, st, R->err))) return rc;
            if ((rc = h->apply(h->user, s, st, R->err))) return rc;
        } else if (st->kind == CU_PLAY_WAIT_BAKES) {
            cu_play_item it;
            bool have = false;
            if ((rc = wait_bakes(R, st, &it, &have, t))) return rc;
            if (have && (rc = push_item(R->r, &it))) return rc;
        }
        (*next)++;
    }
    return 0;
}

/* Sun paths (a "sun" step with "until"): in every frame of (t, until] the sun at the time's
 * azimuth and elevation, linear between the step's and its "to_" ones. */
static cu_status sun_paths(runner *R, double t, int next) {
    const cu_play_script *s = R->s;
    cu_status rc;
    for (int i = 0; i < next; i++) {
        const cu_play_step *st = &s->steps[i];
        if (st->kind != CU_PLAY_SUN || !st->sun_path || t <= st->t + 1e-9 || t > st->until + 1e-9) continue;
        cu_play_step now = *st;
        double f = (t - st->t) / (st->until - st->t);
        double az = (st->azimuth[0] + f * (st->azimuth[1] - st->azimuth[0])) * CU_DEG;
        double el = (st->elevation[0] + f * (st->elevation[1] - st->elevation[0])) * CU_DEG;
        now.direction[0] = cos(el) * cos(az);
        now.direction[1] = sin(el);
        now.direction[2] = cos(el) * sin(az);
        now.has_direction = true;
        if ((rc = cu_play_apply_action(&R->scene, s, &now, R->err))) return rc;
        if ((rc = R->h->apply(R->h->user, s, &now, R->err))) return rc;
    }
    return 0;
}

/* Advance the host to frame k and draw it into R->cur, seen from the script's camera at time t
 * (*v); *cpu_ms, *wall_ms: what the step and the drawing cost. Steps first_due..next-1 are due at
 * this frame. */
static cu_status draw_frame(runner *R, int k, double t, int first_due, int next, cu_play_view *v, double *cpu_ms,
                            double *wall_ms) {
    const cu_play_script *s = R->s;
    const cu_play_host *h = R->h;
    cu_status rc;
    double c0 = cu_thread_cpu_seconds(), w0 = cu_wall_seconds();
    if ((rc = h->step(h->user, k ? s->step : 0, R->err))) return rc;
    *v = (cu_play_view){.fov = s->fov > 0 ? s->fov : (R->scene.camera.fov > 0 ? R->scene.camera.fov : 60),
                        .width = s->width, .height = s->height};
    cu_play_camera_at(s, &R->scene, t, v->eye, v->look);
    R->cur.want_clouds = needs_clouds_layer(R, t);
    for (int i = first_due; i < next; i++) /* metrics may be measured on the clouds alone */
        if (s->steps[i].kind == CU_PLAY_ASSERT_METRIC) R->cur.want_clouds = true;
    if (R->cur.want_clouds) memset(R->cur.clouds.rgba, 0, (size_t)s->width * (size_t)s->height * 4 * sizeof(float));
    if ((rc = h->render(h->user, v, &R->cur, R->err))) return rc;
    *cpu_ms = (cu_thread_cpu_seconds() - c0) * 1e3;
    *wall_ms = (cu_wall_seconds() - w0) * 1e3;
    return 0;
}

/* Feed the frame at time t to the interval assertions open at t: its cost (frame time), its
 * change from the previous frame (no pop; moved: the camera moved since). */
static cu_status track_intervals(runner *R, double t, bool moved, double cpu_ms, double wall_ms) {
    const cu_play_script *s = R->s;
    cu_status rc;
    for (int i = 0; i < s->step_count; i++) {
        const cu_play_step *st = &s->steps[i];
        track *tk = &R->tracks[i];
        if (tk->done || t < st->t - 1e-9 || t > st->until + 1e-9) continue;
        if (st->kind == CU_PLAY_ASSERT_METRIC && st->every_frame) {
            double v = NAN;
            int q = R->h->metric ? R->h->metric(R->h->user, st->metric, &v) : CU_PLAY_METRIC_UNKNOWN;
            if (q == CU_PLAY_METRIC_UNKNOWN) {
                tk->munknown = true;
            } else if (q == CU_PLAY_METRIC_UNAVAILABLE) {
                char why[300];
                if (!clouds_missing(R, why, sizeof why)) snprintf(why, sizeof why, "the host cannot measure it now");
                tk->unavailable = true;
                snprintf(tk->why, sizeof tk->why, "%.250s", why);
            } else {
                bool ok = cu_play_cmp_holds(st->cmp, v, st->tolerance, st->eq_tol);
                /* the worst: farthest on the failing side of the threshold */
                bool lower = st->cmp == CU_CMP_LT || st->cmp == CU_CMP_LE;
                double bad = st->cmp == CU_CMP_EQ ? fabs(v - st->tolerance) : lower ? v : -v;
                double was = st->cmp == CU_CMP_EQ ? fabs(tk->mworst - st->tolerance) : lower ? tk->mworst : -tk->mworst;
                if (tk->mframes == 0 || bad > was || !isfinite(v)) {
                    tk->mworst = v;
                    tk->mworst_t = t;
                }
                if (!ok && tk->mfails++ == 0) tk->mfirst_fail_t = t;
                tk->mframes++;
            }
            continue;
        }
        if (st->kind == CU_PLAY_ASSERT_FRAME) {
            double ms = st->wall ? wall_ms : cpu_ms;
            tk->sum += ms;
            tk->n++;
            if (ms > tk->max) {
                tk->max = ms;
                tk->max_t_frame = t;
            }
        } else if (st->kind == CU_PLAY_ASSERT_NO_POP) {
            char why[300];
            if (!st->whole_frame && R->scene_has_clouds && clouds_missing(R, why, sizeof why)) {
                tk->unavailable = true;
                snprintf(tk->why, sizeof tk->why, "%.250s", why);
                continue;
            }
            /* a pair counts when both frames lie in the interval and the camera moved */
            if (R->have_prev && moved && t - s->step >= st->t - 1e-9) {
                double ch;
                long px = 0;
                if (st->whole_frame) {
                    ch = cu_play_image_mae(R->cur.rgba8, R->prev.rgba8, s->width, s->height);
                    px = (long)s->width * s->height;
                } else {
                    ch = cu_play_cloud_change(&R->cur.clouds, &R->prev.clouds, &px);
                }
                tk->cloud_pixels_seen += px;
                if ((rc = track_push(tk, ch, t))) {
                    cu_error_set(R->err, CU_EXIT_IO, "play: out of memory");
                    return rc;
                }
                if (ch > tk->max_change || tk->nchanges == 1) {
                    tk->max_change = ch;
                    tk->max_t = t;
                }
            }
        }
    }
    return 0;
}

/* The point steps due at this frame (first_due..next-1): screenshots and point assertions. */
static cu_status point_steps(runner *R, int first_due, int next, double t) {
    const cu_play_desc *d = R->d;
    cu_play_report *r = R->r;
    cu_status rc;
    for (int i = first_due; i < next; i++) {
        const cu_play_step *st = &R->s->steps[i];
        if (st->kind == CU_PLAY_SCREENSHOT && d->out_dir) {
            char name[300];
            snprintf(name, sizeof name, "%s.png", st->file);
            if ((rc = write_png(d->out_dir, name, &R->cur, R->err))) return rc;
            if (r->screenshots < 64) snprintf(r->screenshot_files[r->screenshots], 128, "%.120s", name);
            r->screenshots++;
        } else if (st->kind == CU_PLAY_ASSERT_IMAGE || st->kind == CU_PLAY_ASSERT_BAKES ||
                   (st->kind == CU_PLAY_ASSERT_METRIC && !st->every_frame)) {
            cu_play_item it;
            item_init(&it, st);
            double m0 = cu_wall_seconds();
            check_point(R, st, &it, t);
            it.seconds = cu_wall_seconds() - m0;
            if ((rc = push_item(r, &it))) return rc;
        }
    }
    return 0;
}

/* The verdicts of the intervals that end at frame k (time t); the last frame ends every one. */
static cu_status end_intervals(runner *R, cu_play_item *pending, int k, double t) {
    const cu_play_script *s = R->s;
    cu_status rc;
    for (int i = 0; i < s->step_count; i++) {
        const cu_play_step *st = &s->steps[i];
        bool interval = st->kind == CU_PLAY_ASSERT_NO_POP || st->kind == CU_PLAY_ASSERT_FRAME ||
                        (st->kind == CU_PLAY_ASSERT_METRIC && st->every_frame);
        if (!interval || R->tracks[i].done) continue;
        if (st->until <= t + 1e-9 || k == s->frames - 1) {
            if (st->t > t + 1e-9) continue;
            item_init(&pending[i], st);
            finish_interval(R, st, &R->tracks[i], &pending[i]);
            R->tracks[i].done = true;
            if ((rc = push_item(R->r, &pending[i]))) return rc;
        }
    }
    return 0;
}

/* Frame k's row of frames.csv (the header first): camera, cost, change from the previous frame. */
static void frame_csv_row(runner *R, int k, double t, const cu_play_view *v, double cpu_ms, double wall_ms) {
    const cu_play_script *s = R->s;
    double fch = R->have_prev ? cu_play_image_mae(R->cur.rgba8, R->prev.rgba8, s->width, s->height) : 0;
    long cpx = 0;
    double cch = R->have_prev && R->cur.want_clouds && R->prev_had_clouds ? cu_play_cloud_change(&R->cur.clouds, &R->prev.clouds, &cpx) : NAN;
    if (k == 0) csv_row(R, "frame,t,eye_x,eye_y,eye_z,look_x,look_y,look_z,cpu_ms,wall_ms,frame_change,cloud_change,cloud_pixels\n");
    csv_row(R, "%d,%.6f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.6f,%.6f,%ld\n", k, t, v->eye[0], v->eye[1], v->eye[2],
            v->look[0], v->look[1], v->look[2], cpu_ms, wall_ms, fch, cch, cpx);
}

/* The frame just drawn becomes the previous one (the next frame draws into the other buffer). */
static void frame_advance(runner *R, const cu_play_view *v) {
    cu_play_frame tmp = R->prev;
    R->prev = R->cur;
    R->cur = tmp;
    R->have_prev = true;
    R->prev_had_clouds = R->prev.want_clouds;
    memcpy(R->prev_eye, v->eye, sizeof v->eye);
    memcpy(R->prev_look, v->look, sizeof v->look);
}

/* Anything not reached fails (cannot happen after validation, but never drop an assertion);
 * next: the first step never started. */
static cu_status fail_unreached(runner *R, int next) {
    const cu_play_script *s = R->s;
    cu_status rc;
    for (int i = 0; i < s->step_count; i++) {
        const cu_play_step *st = &s->steps[i];
        bool interval = st->kind == CU_PLAY_ASSERT_NO_POP || st->kind == CU_PLAY_ASSERT_FRAME ||
                        (st->kind == CU_PLAY_ASSERT_METRIC && st->every_frame);
        if ((interval && !R->tracks[i].done) || (!interval && cu_play_step_is_assertion(st->kind) && i >= next)) {
            cu_play_item it;
            item_init(&it, st);
            verdict(&it, CU_PLAY_FAILED, NAN, 0, st->t, "never evaluated (the run ended at %g s)", (s->frames - 1) * s->step);
            if ((rc = push_item(R->r, &it))) return rc;
        }
    }
    return 0;
}

cu_status cu_play_run(const cu_play_desc *d, cu_play_report *r, cu_error *err) {
    memset(r, 0, sizeof *r);
    const cu_play_script *s = d->script;
    const cu_play_host *h = d->host;
    snprintf(r->script, sizeof r->script, "%s", s->name[0] ? s->name : "playthrough");
    runner R = {.d = d, .s = s, .h = h, .r = r, .err = err};
    double wall0 = cu_wall_seconds();
    cu_status rc = cu_play_script_load_scene(s, &R.scene, err);
    if (rc) return rc;
    /* the sun and bake settings of the steps that open the script at t = 0 are the scene the host
     * is made with (its clouds are first baked for them, not baked and then relit or rebaked at
     * the first frame) */
    while (R.preloaded < s->step_count && s->steps[R.preloaded].t <= 1e-9 &&
           (s->steps[R.preloaded].kind == CU_PLAY_SUN || s->steps[R.preloaded].kind == CU_PLAY_BAKE_SETTING)) {
        if ((rc = cu_play_apply_action(&R.scene, s, &s->steps[R.preloaded], err))) return rc;
        R.preloaded++;
    }
    R.tracks = calloc((size_t)(s->step_count ? s->step_count : 1), sizeof *R.tracks);
    cu_play_item *pending = calloc((size_t)(s->step_count ? s->step_count : 1), sizeof *pending);
    if (!R.tracks || !pending || frame_alloc(&R.cur, s->width, s->height) || frame_alloc(&R.prev, s->width, s->height)) {
        cu_error_set(err, CU_EXIT_IO, "play: out of memory");
        rc = CU_EXIT_IO;
        goto done;
    }
    if (d->out_dir && (rc = cu_mkdirs(d->out_dir, err))) goto done;
    if (d->frames_dir && (rc = cu_mkdirs(d->frames_dir, err))) goto done;
    if ((rc = h->load(h->user, &R.scene, err))) goto done;
    r->clouds_available = h->clouds_available ? h->clouds_available(h->user, r->clouds_why, sizeof r->clouds_why) : false;
    if (!r->clouds_available && !r->clouds_why[0]) snprintf(r->clouds_why, sizeof r->clouds_why, "the host draws no clouds");
    R.scene_has_clouds = R.scene.cloud_count > 0 || script_adds_clouds(s);

    int next = 0; /* next step to start */
    double cpu_sum = 0, wall_sum = 0;
    double run0 = cu_wall_seconds();
    for (int k = 0; k < s->frames; k++) {
        double t = k * s->step;
        if (s->realtime) /* script time never ahead of the wall clock */
            for (double wait = run0 + t - cu_wall_seconds(); wait > 0; wait = run0 + t - cu_wall_seconds()) {
                double w = fmin(wait, 0.05);
                struct timespec ts = {(time_t)w, (long)((w - floor(w)) * 1e9)};
                nanosleep(&ts, NULL);
            }
        int first_due = next;
        if ((rc = start_due_steps(&R, t, &next))) goto done;
        if ((rc = sun_paths(&R, t, next))) goto done;
        cu_play_view v;
        double cpu_ms, wall_ms;
        if ((rc = draw_frame(&R, k, t, first_due, next, &v, &cpu_ms, &wall_ms))) goto done;
        cpu_sum += cpu_ms;
        wall_sum += wall_ms;
        if (cpu_ms > r->frame_cpu_ms_max) r->frame_cpu_ms_max = cpu_ms;
        if (wall_ms > r->frame_wall_ms_max) r->frame_wall_ms_max = wall_ms;
        r->frames = k + 1;
        bool moved = false;
        for (int c = 0; c < 3; c++)
            if (fabs(v.eye[c] - R.prev_eye[c]) > 1e-9 || fabs(v.look[c] - R.prev_look[c]) > 1e-9) moved = true;
        if ((rc = track_intervals(&R, t, moved, cpu_ms, wall_ms))) goto done;
        if ((rc = point_steps(&R, first_due, next, t))) goto done;
        if ((rc = end_intervals(&R, pending, k, t))) goto done;
        frame_csv_row(&R, k, t, &v, cpu_ms, wall_ms);
        if (d->frames_dir) {
            char name[64];
            snprintf(name, sizeof name, "frame_%05d.png", k);
            if ((rc = write_png(d->frames_dir, name, &R.cur, err))) goto done;
        }
        if (d->on_frame) d->on_frame(d->on_frame_user, k, s->frames, t, &R.cur);
        frame_advance(&R, &v);
    }
    if ((rc = fail_unreached(&R, next))) goto done;
    if (d->out_dir && R.csv) {
        char path[1100];
        cu_path_join(path, sizeof path, d->out_dir, "frames.csv");
        if ((rc = cu_write_file_atomic(path, R.csv, R.csv_len, err))) goto done;
    }
    if (r->frames) {
        r->frame_cpu_ms_mean = cpu_sum / r->frames;
        r->frame_wall_ms_mean = wall_sum / r->frames;
    }
done:
    if (h->unload) h->unload(h->user);
    for (int i = 0; i < r->count; i++) {
        if (r->items[i].outcome == CU_PLAY_PASSED) r->passed++;
        else if (r->items[i].outcome == CU_PLAY_FAILED) r->failed++;
        else r->unavailable++;
    }
    r->wall_s = cu_wall_seconds() - wall0;
    if (R.tracks)
        for (int i = 0; i < s->step_count; i++) {
            free(R.tracks[i].changes);
            free(R.tracks[i].times);
        }
    free(R.tracks);
    free(pending);
    frame_free(&R.cur);
    frame_free(&R.prev);
    cu_scene_free(&R.scene);
    free(R.csv);
    if (rc == CU_EXIT_IO && err && !err->msg[0]) cu_error_set(err, CU_EXIT_IO, "play: out of memory");
    return rc;
}

void cu_play_report_free(cu_play_report *r) {
    free(r->items);
    memset(r, 0, sizeof *r);
}

int cu_play_exit_code(const cu_play_report *r) { return (r->failed || r->unavailable) ? CU_EXIT_CHECK : CU_EXIT_OK; }

void cu_play_summary(const cu_play_report *r, char *buf, size_t cap) {
    int n = snprintf(buf, cap, "play: %s: %d passed, %d failed, %d unavailable; %d frames in %.2f s (frame CPU %.2f ms mean, %.2f ms max)",
                     r->script, r->passed, r->failed, r->unavailable, r->frames, r->wall_s, r->frame_cpu_ms_mean,
                     r->frame_cpu_ms_max);
    if (n > 0 && (size_t)n < cap && r->unavailable)
        snprintf(buf + n, cap - (size_t)n, "%s — clouds not available: %s", r->failed ? "" : "; only unavailable assertions failed",
                 r->clouds_why);
}
