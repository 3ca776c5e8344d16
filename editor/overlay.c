/* overlay.c — the 2-D draw list of overlay.h (no GL): rectangles, thick lines and
 * stb_easy_font text (Debian libstb-dev, header only: its quads become two triangles each). */
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <stb/stb_easy_font.h>

#include "core/util.h"
#include "editor/overlay.h"

static float *grow(cu_ovl *o, int verts) {
    size_t cap = (size_t)o->cap;
    if (!cu_grow((void **)&o->v, &cap, (size_t)(o->n + verts), 6 * sizeof *o->v, 1024, INT_MAX)) return NULL;
    o->cap = (int)cap;
    float *p = o->v + 6 * o->n;
    o->n += verts;
    return p;
}

static void vert(float *p, float x, float y, const float c[4]) {
    p[0] = x;
    p[1] = y;
    memcpy(p + 2, c, 4 * sizeof *c);
}

static void quad(cu_ovl *o, const float x[4], const float y[4], const float c[4]) {
    float *p = grow(o, 6);
    if (!p) return;
    int idx[6] = {0, 1, 2, 0, 2, 3};
    for (int k = 0; k < 6; k++) vert(p + 6 * k, x[idx[k]], y[idx[k]], c);
}

void cu_ovl_clear(cu_ovl *o) { o->n = 0; }

void cu_ovl_free(cu_ovl *o) {
    free(o->v);
    memset(o, 0, sizeof *o);
}

void cu_ovl_rect(cu_ovl *o, float x, float y, float w, float h, const float c[4]) {
    quad(o, (float[4]){x, x + w, x + w, x}, (float[4]){y, y, y + h, y + h}, c);
}

void cu_ovl_line(cu_ovl *o, float x0, float y0, float x1, float y1, float width, const float c[4]) {
    float dx = x1 - x0, dy = y1 - y0, l = sqrtf(dx * dx + dy * dy);
    if (!(l > 0)) return;
    float nx = -dy / l * width * 0.5f, ny = dx / l * width * 0.5f;
    quad(o, (float[4]){x0 + nx, x1 + nx, x1 - nx, x0 - nx}, (float[4]){y0 + ny, y1 + ny, y1 - ny, y0 - ny}, c);
}

float cu_ovl_text_width(const char *text, float scale) {
    return (float)stb_easy_font_width((char *)text) * scale;
}

float cu_ovl_text(cu_ovl *o, float x, float y, float scale, const char *text, const float c[4]) {
    static char buf[64 * 1024];
    int nq = stb_easy_font_print(0, 0, (char *)text, NULL, buf, sizeof buf);
    for (int q = 0; q < nq; q++) {
        const float *v = (const float *)(buf + (size_t)q * 4 * 16); /* x, y, z, colour bytes */
        float xs[4], ys[4];
        for (int k = 0; k < 4; k++) {
            xs[k] = x + v[4 * k] * scale;
            ys[k] = y + v[4 * k + 1] * scale;
        }
        quad(o, xs, ys, c);
    }
    return cu_ovl_text_width(text, scale);
}
