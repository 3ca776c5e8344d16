/* image.c — see image.h. stb_image / stb_image_write come from Debian's compiled libstb, so no
 * *_IMPLEMENTATION is defined here. */
#include "core/image.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <stb_image.h>
#include <stb_image_write.h>

#include "core/util.h"

cu_status cu_image_alloc(cu_image *img, int width, int height) {
    img->width = img->height = 0;
    img->rgba = NULL;
    if (width <= 0 || height <= 0 || width > 65536 || height > 65536) return CU_EXIT_INPUT;
    img->rgba = calloc((size_t)width * (size_t)height * 4, sizeof(float));
    if (!img->rgba) return CU_EXIT_IO;
    img->width = width;
    img->height = height;
    return 0;
}

void cu_image_free(cu_image *img) {
    if (!img) return;
    free(img->rgba);
    img->rgba = NULL;
    img->width = img->height = 0;
}

float cu_srgb_encode(float x) {
    if (!(x > 0.0f)) return 0.0f;
    if (x >= 1.0f) return 1.0f;
    return x <= 0.0031308f ? 12.92f * x : 1.055f * powf(x, 1.0f / 2.4f) - 0.055f;
}

float cu_srgb_decode(float s) {
    if (!(s > 0.0f)) return 0.0f;
    if (s >= 1.0f) return 1.0f;
    return s <= 0.04045f ? s / 12.92f : powf((s + 0.055f) / 1.055f, 2.4f);
}

static uint8_t to_u8(float v) {
    if (!(v > 0.0f)) return 0;
    if (v >= 1.0f) return 255;
    return (uint8_t)lrintf(v * 255.0f);
}

void cu_image_to_rgba8(const cu_image *img, uint8_t *out) {
    size_t n = (size_t)img->width * (size_t)img->height;
    for (size_t i = 0; i < n; i++) {
        const float *p = img->rgba + 4 * i;
        float a = p[3];
        if (!(a > 0.0f)) a = 0.0f;
        if (a > 1.0f) a = 1.0f;
        for (int c = 0; c < 3; c++) {
            float straight = a > 1e-6f ? p[c] / a : 0.0f;
            out[4 * i + (size_t)c] = to_u8(cu_srgb_encode(straight));
        }
        out[4 * i + 3] = to_u8(a);
    }
}

void cu_image_from_rgba8(cu_image *img, const uint8_t *in) {
    size_t n = (size_t)img->width * (size_t)img->height;
    for (size_t i = 0; i < n; i++) {
        float a = in[4 * i + 3] / 255.0f;
        for (int c = 0; c < 3; c++) img->rgba[4 * i + (size_t)c] = cu_srgb_decode(in[4 * i + (size_t)c] / 255.0f) * a;
        img->rgba[4 * i + 3] = a;
    }
}

typedef struct membuf {
    unsigned char *data;
    size_t len, cap;
    int failed;
} membuf;

static void membuf_write(void *ctx, void *data, int size) {
    membuf *m = ctx;
    if (m->failed || size <= 0) return;
    if (m->len + (size_t)size > m->cap) {
        size_t nc = m->cap ? m->cap * 2 : 65536;
        while (nc < m->len + (size_t)size) nc *= 2;
        unsigned char *nd = realloc(m->data, nc);
        if (!nd) {
            m->failed = 1;
            return;
        }
        m->data = nd;
        m->cap = nc;
    }
    memcpy(m->data + m->len, data, (size_t)size);
    m->len += (size_t)size;
}

/* The encoder's settings, set once (they are globals of libstb; no thread writes them after).
 * stb's default tries all five PNG filters per row and searches zlib matches at level 8; a fixed
 * "sub" filter at level 3 encodes a baked 256² view in about 55% of the CPU time for files about
 * 8% larger (docs/performance.md, measured on 34 views of the paper configuration). The pixels
 * are the same; only the compressed bytes differ. */
static pthread_once_t g_png_once = PTHREAD_ONCE_INIT;
static void png_settings(void) {
    stbi_write_png_compression_level = 3;
    stbi_write_force_png_filter = 1;
}

cu_status cu_png_write_rgba8(const char *path, int w, int h, int channels, const uint8_t *px, cu_error *err) {
    pthread_once(&g_png_once, png_settings);
    membuf m = {0};
    int ok = stbi_write_png_to_func(membuf_write, &m, w, h, channels, px, w * channels);
    if (!ok || m.failed) {
        free(m.data);
        cu_error_set(err, CU_EXIT_IO, "%s: PNG encoding failed", path);
        return CU_EXIT_IO;
    }
    cu_status st = cu_write_file_atomic(path, m.data, m.len, err);
    free(m.data);
    return st;
}

cu_status cu_image_write_png(const cu_image *img, const char *path, cu_error *err) {
    size_t n = (size_t)img->width * (size_t)img->height * 4;
    uint8_t *px = malloc(n);
    if (!px) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
        return CU_EXIT_IO;
    }
    cu_image_to_rgba8(img, px);
    cu_status st = cu_png_write_rgba8(path, img->width, img->height, 4, px, err);
    free(px);
    return st;
}

cu_status cu_image_read_png(cu_image *img, const char *path, cu_error *err) {
    int w, h, n;
    unsigned char *px = stbi_load(path, &w, &h, &n, 4);
    if (!px) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: cannot read PNG: %s", path, stbi_failure_reason());
        return CU_EXIT_INPUT;
    }
    if (cu_image_alloc(img, w, h) != 0) {
        stbi_image_free(px);
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
        return CU_EXIT_IO;
    }
    cu_image_from_rgba8(img, px);
    stbi_image_free(px);
    return 0;
}

cu_status cu_pfm_write(const char *path, int w, int h, int channels, const float *data, cu_error *err) {
    char header[64];
    int hl = snprintf(header, sizeof header, "%s\n%d %d\n-1.0\n", channels == 3 ? "PF" : "Pf", w, h);
    size_t row = (size_t)w * (size_t)channels * sizeof(float);
    size_t total = (size_t)hl + row * (size_t)h;
    unsigned char *buf = malloc(total);
    if (!buf) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
        return CU_EXIT_IO;
    }
    memcpy(buf, header, (size_t)hl);
    for (int y = 0; y < h; y++) /* PFM rows go bottom to top */
        memcpy(buf + hl + row * (size_t)y, data + (size_t)(h - 1 - y) * (size_t)w * (size_t)channels, row);
    cu_status st = cu_write_file_atomic(path, buf, total, err);
    free(buf);
    return st;
}

cu_status cu_image_write_pfm_pair(const cu_image *img, const char *prefix, cu_error *err) {
    size_t n = (size_t)img->width * (size_t)img->height;
    float *rgb = malloc(n * 3 * sizeof(float));
    float *a = malloc(n * sizeof(float));
    if (!rgb || !a) {
        free(rgb);
        free(a);
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", prefix);
        return CU_EXIT_IO;
    }
    for (size_t i = 0; i < n; i++) {
        for (int c = 0; c < 3; c++) rgb[3 * i + (size_t)c] = img->rgba[4 * i + (size_t)c];
        a[i] = img->rgba[4 * i + 3];
    }
    char path[4096];
    snprintf(path, sizeof path, "%s.pfm", prefix);
    cu_status st = cu_pfm_write(path, img->width, img->height, 3, rgb, err);
    if (st == 0) {
        snprintf(path, sizeof path, "%s_alpha.pfm", prefix);
        st = cu_pfm_write(path, img->width, img->height, 1, a, err);
    }
    free(rgb);
    free(a);
    return st;
}

/* Reads one whitespace-delimited token from the header. */
static int pfm_token(const uint8_t *buf, size_t len, size_t *pos, char *out, size_t cap) {
    while (*pos < len && (buf[*pos] == ' ' || buf[*pos] == '\n' || buf[*pos] == '\r' || buf[*pos] == '\t')) (*pos)++;
    size_t n = 0;
    while (*pos < len && !(buf[*pos] == ' ' || buf[*pos] == '\n' || buf[*pos] == '\r' || buf[*pos] == '\t')) {
        if (n + 1 >= cap) return -1;
        out[n++] = (char)buf[(*pos)++];
    }
    out[n] = 0;
    return n > 0 ? 0 : -1;
}

cu_status cu_pfm_parse(const uint8_t *buf, size_t len, int *w, int *h, int *channels, float **data, cu_error *err) {
    char tok[32];
    size_t pos = 0;
    *data = NULL;
    if (pfm_token(buf, len, &pos, tok, sizeof tok) != 0 || (strcmp(tok, "PF") && strcmp(tok, "Pf"))) {
        cu_error_set(err, CU_EXIT_INPUT, "PFM: bad magic");
        return CU_EXIT_INPUT;
    }
    int ch = tok[1] == 'F' ? 3 : 1;
    char tw[32], th[32], ts[32];
    if (pfm_token(buf, len, &pos, tw, sizeof tw) || pfm_token(buf, len, &pos, th, sizeof th) ||
        pfm_token(buf, len, &pos, ts, sizeof ts)) {
        cu_error_set(err, CU_EXIT_INPUT, "PFM: truncated header");
        return CU_EXIT_INPUT;
    }
    char *end;
    long lw = strtol(tw, &end, 10);
    if (*end) lw = -1;
    long lh = strtol(th, &end, 10);
    if (*end) lh = -1;
    double scale = strtod(ts, &end);
    if (*end || !isfinite(scale) || scale == 0.0) {
        cu_error_set(err, CU_EXIT_INPUT, "PFM: bad scale");
        return CU_EXIT_INPUT;
    }
    if (lw <= 0 || lh <= 0 || lw > 65536 || lh > 65536) {
        cu_error_set(err, CU_EXIT_INPUT, "PFM: bad size");
        return CU_EXIT_INPUT;
    }
    pos++; /* exactly one whitespace byte after the scale */
    size_t row = (size_t)lw * (size_t)ch;
    size_t need = row * (size_t)lh * sizeof(float);
    if (pos > len || len - pos < need) {
        cu_error_set(err, CU_EXIT_INPUT, "PFM: truncated data (%zu of %zu bytes)", pos > len ? 0 : len - pos, need);
        return CU_EXIT_INPUT;
    }
    float *d = malloc(need);
    if (!d) {
        cu_error_set(err, CU_EXIT_IO, "PFM: out of memory");
        return CU_EXIT_IO;
    }
    int big = scale > 0;
    for (long y = 0; y < lh; y++) {
        const uint8_t *src = buf + pos + (size_t)y * row * 4;
        float *dst = d + (size_t)(lh - 1 - y) * row;
        for (size_t i = 0; i < row; i++) {
            uint8_t b[4];
            memcpy(b, src + 4 * i, 4);
            if (big) {
                uint8_t t = b[0]; b[0] = b[3]; b[3] = t;
                t = b[1]; b[1] = b[2]; b[2] = t;
            }
            memcpy(&dst[i], b, 4);
        }
    }
    *w = (int)lw;
    *h = (int)lh;
    *channels = ch;
    *data = d;
    return 0;
}

cu_status cu_pfm_read(const char *path, int *w, int *h, int *channels, float **data, cu_error *err) {
    size_t len;
    char *buf = cu_read_file(path, &len, (size_t)1 << 32, err);
    if (!buf) return err ? err->status : CU_EXIT_IO;
    cu_status st = cu_pfm_parse((const uint8_t *)buf, len, w, h, channels, data, err);
    free(buf);
    return st;
}
