/* report_plot.c — log–log SVG scatter plots with the Pareto front marked (docs/accuracy.md).
 *
 * Hand-written SVG (no dependency): axes with decade ticks, one colour per series, a label per
 * point, the non-dominated points (min x, min y over all series) joined by a dashed staircase and
 * ringed. Written atomically like every user-visible file.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "report/report.h"

typedef struct sbuf {
    char *p;
    size_t n, cap;
} sbuf;

static void sb_printf(sbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void sb_printf(sbuf *b, const char *fmt, ...) {
    va_list ap;
    for (;;) {
        va_start(ap, fmt);
        int k = vsnprintf(b->p ? b->p + b->n : NULL, b->p ? b->cap - b->n : 0, fmt, ap);
        va_end(ap);
        if (k < 0) return;
        if (b->p && b->n + (size_t)k < b->cap) {
            b->n += (size_t)k;
            return;
        }
        size_t nc = (b->cap + (size_t)k + 1) * 2;
        char *q = realloc(b->p, nc);
        if (!q) return;
        b->p = q;
        b->cap = nc;
    }
}

static void sb_text(sbuf *b, const char *s) {
    for (; s && *s; s++) {
        if (*s == '<') sb_printf(b, "&lt;");
        else if (*s == '>') sb_printf(b, "&gt;");
        else if (*s == '&') sb_printf(b, "&amp;");
        else sb_printf(b, "%c", *s);
    }
}

typedef struct pt {
    double x, y;
    int series;
    bool clamped;
} pt;

static int by_x(const void *a, const void *b) {
    const pt *p = a, *q = b;
    return (p->x > q->x) - (p->x < q->x);
}

cu_status cu_report_plot_svg(const char *path, const char *title, const char *xlabel, const char *ylabel,
                             const cu_report_series *series, int nseries, cu_error *err) {
    static const char *colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf"};
    const double W = 640, H = 420, L = 70, R = 160, T = 40, B = 55;
    int total = 0;
    for (int s = 0; s < nseries; s++) total += series[s].n;
    pt *p = calloc((size_t)(total > 0 ? total : 1), sizeof *p);
    double *xs = calloc((size_t)(total > 0 ? total : 1), sizeof *xs), *ys = calloc((size_t)(total > 0 ? total : 1), sizeof *ys);
    bool *on = calloc((size_t)(total > 0 ? total : 1), 1);
    if (!p || !xs || !ys || !on) {
        free(p); free(xs); free(ys); free(on);
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
        return CU_EXIT_IO;
    }
    double xmin = INFINITY, xmax = -INFINITY, ymin = INFINITY, ymax = -INFINITY;
    int k = 0;
    for (int s = 0; s < nseries; s++)
        for (int i = 0; i < series[s].n; i++, k++) {
            p[k] = (pt){series[s].x[i], series[s].y[i], s, false};
            if (isfinite(p[k].x) && p[k].x > 0) { xmin = fmin(xmin, p[k].x); xmax = fmax(xmax, p[k].x); }
            if (isfinite(p[k].y) && p[k].y > 0) { ymin = fmin(ymin, p[k].y); ymax = fmax(ymax, p[k].y); }
        }
    if (!isfinite(xmin)) { xmin = 1e-3; xmax = 1; }
    if (!isfinite(ymin)) { ymin = 1e-3; ymax = 1; }
    double lx0 = floor(log10(xmin)), lx1 = ceil(log10(xmax)), ly0 = floor(log10(ymin)), ly1 = ceil(log10(ymax));
    if (lx1 <= lx0) lx1 = lx0 + 1;
    if (ly1 <= ly0) ly1 = ly0 + 1;
    for (int i = 0; i < total; i++) {
        if (!(isfinite(p[i].x) && p[i].x > 0)) { p[i].x = pow(10, lx0); p[i].clamped = true; }
        if (!(isfinite(p[i].y) && p[i].y > 0)) { p[i].y = pow(10, ly0); p[i].clamped = true; }
        xs[i] = p[i].x;
        ys[i] = p[i].y;
    }
    cu_report_pareto(xs, ys, total, on);
#define PX(v) (L + (log10(v) - lx0) / (lx1 - lx0) * (W - L - R))
#define PY(v) (H - B - (log10(v) - ly0) / (ly1 - ly0) * (H - T - B))
    sbuf b = {0};
    sb_printf(&b, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%g\" height=\"%g\" viewBox=\"0 0 %g %g\" "
                  "font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n",
              W, H, W, H);
    sb_printf(&b, "<text x=\"%g\" y=\"22\" font-size=\"14\" text-anchor=\"middle\">", (L + W - R) / 2);
    sb_text(&b, title);
    sb_printf(&b, "</text>\n<rect x=\"%g\" y=\"%g\" width=\"%g\" height=\"%g\" fill=\"none\" stroke=\"#444\"/>\n", L, T,
              W - L - R, H - T - B);
    for (double e = lx0; e <= lx1 + 1e-9; e += 1) {
        double x = PX(pow(10, e));
        sb_printf(&b, "<line x1=\"%.1f\" y1=\"%g\" x2=\"%.1f\" y2=\"%g\" stroke=\"#ddd\"/>"
                      "<text x=\"%.1f\" y=\"%g\" text-anchor=\"middle\">1e%d</text>\n", x, T, x, H - B, x, H - B + 15, (int)e);
    }
    for (double e = ly0; e <= ly1 + 1e-9; e += 1) {
        double y = PY(pow(10, e));
        sb_printf(&b, "<line x1=\"%g\" y1=\"%.1f\" x2=\"%g\" y2=\"%.1f\" stroke=\"#ddd\"/>"
                      "<text x=\"%g\" y=\"%.1f\" text-anchor=\"end\">1e%d</text>\n", L, y, W - R, y, L - 5, y + 4, (int)e);
    }
    sb_printf(&b, "<text x=\"%g\" y=\"%g\" text-anchor=\"middle\">", (L + W - R) / 2, H - 15);
    sb_text(&b, xlabel);
    sb_printf(&b, "</text>\n<text transform=\"translate(16,%g) rotate(-90)\" text-anchor=\"middle\">", (T + H - B) / 2);
    sb_text(&b, ylabel);
    sb_printf(&b, "</text>\n");
    /* Pareto staircase */
    pt *front = calloc((size_t)(total > 0 ? total : 1), sizeof *front);
    int nf = 0;
    for (int i = 0; i < total && front; i++)
        if (on[i]) front[nf++] = p[i];
    if (front && nf > 0) {
        qsort(front, (size_t)nf, sizeof *front, by_x);
        sb_printf(&b, "<polyline class=\"pareto\" fill=\"none\" stroke=\"#000\" stroke-dasharray=\"4 3\" points=\"");
        for (int i = 0; i < nf; i++) {
            if (i) sb_printf(&b, "%.1f,%.1f ", PX(front[i].x), PY(front[i - 1].y));
            sb_printf(&b, "%.1f,%.1f ", PX(front[i].x), PY(front[i].y));
        }
        sb_printf(&b, "\"/>\n");
    }
    free(front);
    k = 0;
    for (int s = 0; s < nseries; s++) {
        const char *col = colours[s % 7];
        for (int i = 0; i < series[s].n; i++, k++) {
            double x = PX(p[k].x), y = PY(p[k].y);
            sb_printf(&b, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"4\" fill=\"%s\" stroke=\"%s\"/>\n", x, y,
                      p[k].clamped ? "none" : col, col);
            if (on[k]) sb_printf(&b, "<circle class=\"front\" cx=\"%.1f\" cy=\"%.1f\" r=\"7\" fill=\"none\" stroke=\"#000\"/>\n", x, y);
            if (series[s].labels && series[s].labels[i]) {
                sb_printf(&b, "<text x=\"%.1f\" y=\"%.1f\" fill=\"%s\">", x + 6, y - 5, col);
                sb_text(&b, series[s].labels[i]);
                sb_printf(&b, "</text>\n");
            }
        }
        sb_printf(&b, "<circle cx=\"%g\" cy=\"%g\" r=\"4\" fill=\"%s\"/><text x=\"%g\" y=\"%g\">", W - R + 15, T + 10 + 16.0 * s,
                  col, W - R + 25, T + 14 + 16.0 * s);
        sb_text(&b, series[s].name);
        sb_printf(&b, "</text>\n");
    }
    sb_printf(&b, "<circle cx=\"%g\" cy=\"%g\" r=\"7\" fill=\"none\" stroke=\"#000\"/><text x=\"%g\" y=\"%g\">Pareto front</text>\n",
              W - R + 15, T + 10 + 16.0 * nseries, W - R + 25, T + 14 + 16.0 * nseries);
    sb_printf(&b, "</svg>\n");
#undef PX
#undef PY
    cu_status st = b.p ? cu_write_file_atomic(path, b.p, b.n, err) : CU_EXIT_IO;
    if (!b.p) cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
    free(b.p);
    free(p);
    free(xs);
    free(ys);
    free(on);
    return st;
}
