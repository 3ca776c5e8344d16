/* texenc.c — see texenc.h. */
#include "core/texenc.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wmisleading-indentation"
#endif
#define STB_DXT_STATIC
#define STB_DXT_IMPLEMENTATION
#include <stb_dxt.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

int cu_texenc_format_named(const char *name) {
    if (!name) return 0;
    if (!strcmp(name, "la-rgtc")) return CU_TEXENC_LA_RGTC;
    if (!strcmp(name, "bc3")) return CU_TEXENC_BC3;
    return 0;
}

int cu_texenc_levels(int width, int height) {
    int n = 1, m = width > height ? width : height;
    while (m > 1) { m >>= 1; n++; }
    return n;
}

static int lvl_dim(int d, int level) { return (d >> level) > 0 ? d >> level : 1; }

size_t cu_texenc_level_bytes(int format, int width, int height, int level) {
    (void)format; /* both formats: 16 bytes per 4×4 block */
    size_t bw = (size_t)(lvl_dim(width, level) + 3) / 4, bh = (size_t)(lvl_dim(height, level) + 3) / 4;
    return bw * bh * 16;
}

size_t cu_texenc_bytes(int format, int width, int height, int first) {
    size_t b = 0;
    int n = cu_texenc_levels(width, height);
    for (int l = first < 0 ? 0 : first; l < n; l++) b += cu_texenc_level_bytes(format, width, height, l);
    return b;
}

/* One 2×2 box-filter step (premultiplied values; odd sizes repeat the last row/column). */
static cu_status mip_step(const cu_image *src, cu_image *dst) {
    int w = src->width > 1 ? src->width / 2 : 1, h = src->height > 1 ? src->height / 2 : 1;
    if (cu_image_alloc(dst, w, h)) return CU_EXIT_IO;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            int x0 = 2 * x < src->width ? 2 * x : src->width - 1, y0 = 2 * y < src->height ? 2 * y : src->height - 1;
            int x1 = x0 + 1 < src->width ? x0 + 1 : x0, y1 = y0 + 1 < src->height ? y0 + 1 : y0;
            const float *a = src->rgba + 4 * ((size_t)y0 * (size_t)src->width + (size_t)x0);
            const float *b = src->rgba + 4 * ((size_t)y0 * (size_t)src->width + (size_t)x1);
            const float *c = src->rgba + 4 * ((size_t)y1 * (size_t)src->width + (size_t)x0);
            const float *d = src->rgba + 4 * ((size_t)y1 * (size_t)src->width + (size_t)x1);
            float *o = dst->rgba + 4 * ((size_t)y * (size_t)w + (size_t)x);
            for (int k = 0; k < 4; k++) o[k] = 0.25f * ((a[k] + b[k]) + (c[k] + d[k]));
        }
    return 0;
}

cu_status cu_texenc_mip(const cu_image *img, int level, cu_image *out, cu_error *err) {
    memset(out, 0, sizeof *out);
    cu_image cur = {0};
    if (cu_image_alloc(&cur, img->width, img->height)) goto oom;
    memcpy(cur.rgba, img->rgba, (size_t)img->width * (size_t)img->height * 4 * sizeof(float));
    for (int l = 0; l < level; l++) {
        cu_image next = {0};
        if (mip_step(&cur, &next)) { cu_image_free(&cur); goto oom; }
        cu_image_free(&cur);
        cur = next;
    }
    *out = cur;
    return 0;
oom:
    cu_error_set(err, CU_EXIT_IO, "texenc: out of memory");
    return CU_EXIT_IO;
}

/* ---- BC4 (one unsigned channel of 4×4 texels), decoded as Mesa does: integer palette ---- */

static void bc4_palette(int e0, int e1, int pal[8]) {
    pal[0] = e0;
    pal[1] = e1;
    if (e0 > e1) {
        for (int c = 2; c < 8; c++) pal[c] = (e0 * (8 - c) + e1 * (c - 1)) / 7;
    } else {
        for (int c = 2; c < 6; c++) pal[c] = (e0 * (6 - c) + e1 * (c - 1)) / 5;
        pal[6] = 0;
        pal[7] = 255;
    }
}

/* Nearest palette codes for t[16] (0..255 floats); returns the squared error. */
static double bc4_index(const float t[16], int e0, int e1, int code[16]) {
    int pal[8];
    bc4_palette(e0, e1, pal);
    double sse = 0;
    for (int i = 0; i < 16; i++) {
        int best = 0;
        double bd = 1e30;
        for (int c = 0; c < 8; c++) {
            double d = fabs(t[i] - pal[c]);
            if (d < bd) { bd = d; best = c; }
        }
        code[i] = best;
        sse += bd * bd;
    }
    return sse;
}

static int clamp255(double v) { return v < 0 ? 0 : v > 255 ? 255 : (int)lrint(v); }

/* The 8-value mode (e0 > e1 = lo): endpoints from min/max, then one least-squares refit of the
 * endpoints to the chosen codes; a block holding exact 0 (255) keeps lo = 0 (hi = 255). */
static double bc4_mode8(const float t[16], bool zero, bool one, int *e0, int *e1, int code[16]) {
    float mn = 255, mx = 0;
    for (int i = 0; i < 16; i++) { if (t[i] < mn) mn = t[i]; if (t[i] > mx) mx = t[i]; }
    int hi = clamp255(mx), lo = clamp255(mn);
    *e0 = hi;
    *e1 = lo;
    if (hi <= lo) return 1e30;
    double sse = bc4_index(t, hi, lo, code);
    /* position of code c between lo (0) and hi (1) */
    static const double pos[8] = {1, 0, 6.0 / 7, 5.0 / 7, 4.0 / 7, 3.0 / 7, 2.0 / 7, 1.0 / 7};
    double a = 0, b = 0, c = 0, d = 0, e = 0; /* normal equations of t ≈ p·hi + (1 − p)·lo */
    for (int i = 0; i < 16; i++) {
        double p = pos[code[i]], q = 1 - p;
        a += p * p; b += p * q; c += q * q; d += p * t[i]; e += q * t[i];
    }
    double det = a * c - b * b;
    if (fabs(det) > 1e-9) {
        int nh = clamp255((d * c - e * b) / det), nl = clamp255((a * e - b * d) / det);
        if (zero) nl = 0;
        if (one) nh = 255;
        if (nh > nl) {
            int nc[16];
            double s2 = bc4_index(t, nh, nl, nc);
            if (s2 < sse) { sse = s2; hi = nh; lo = nl; memcpy(code, nc, sizeof nc); }
        }
    }
    *e0 = hi;
    *e1 = lo;
    return sse;
}

/* The 6-value mode (e0 ≤ e1) with exact 0 and 255: endpoints from the other values. */
static double bc4_mode6(const float t[16], int *e0, int *e1, int code[16]) {
    float mn = 256, mx = -1;
    for (int i = 0; i < 16; i++)
        if (t[i] != 0 && t[i] != 255) { if (t[i] < mn) mn = t[i]; if (t[i] > mx) mx = t[i]; }
    int lo = mx < 0 ? 0 : clamp255(mn), hi = mx < 0 ? 0 : clamp255(mx);
    *e0 = lo;
    *e1 = hi;
    return bc4_index(t, lo, hi, code);
}

static void bc4_block(const float t[16], unsigned char out[8]) {
    bool zero = false, one = false, same = true;
    for (int i = 0; i < 16; i++) { zero |= t[i] == 0; one |= t[i] == 255; same &= t[i] == t[0]; }
    if (same && (t[0] == 0 || t[0] == 255)) {
        /* all zero (most of a layer lies outside its cloud) or all one: e0 = e1, code 0 */
        memset(out, 0, 8);
        out[0] = out[1] = (unsigned char)t[0];
        return;
    }
    int a0, a1, ac[16], b0 = 0, b1 = 0, bcode[16];
    double sa = bc4_mode8(t, zero, one, &a0, &a1, ac);
    /* the 6-value mode only pays where exact 0 or 255 are in the block (or mode 8 cannot be used) */
    double sb = zero || one || sa >= 1e30 ? bc4_mode6(t, &b0, &b1, bcode) : 1e30;
    bool use8 = sa < sb;
    int e0 = use8 ? a0 : b0, e1 = use8 ? a1 : b1;
    const int *code = use8 ? ac : bcode;
    out[0] = (unsigned char)e0;
    out[1] = (unsigned char)e1;
    uint64_t bits = 0;
    for (int i = 0; i < 16; i++) bits |= (uint64_t)code[i] << (3 * i);
    for (int k = 0; k < 6; k++) out[2 + k] = (unsigned char)(bits >> (8 * k));
}

static void bc4_decode(const unsigned char in[8], int v[16]) {
    int pal[8];
    bc4_palette(in[0], in[1], pal);
    uint64_t bits = 0;
    for (int k = 0; k < 6; k++) bits |= (uint64_t)in[2 + k] << (8 * k);
    for (int i = 0; i < 16; i++) v[i] = pal[(bits >> (3 * i)) & 7];
}

/* BC1 colour in the 4-colour mode (how BC3's colour block is read), as 8-bit RGB. */
static void bc1_decode(const unsigned char in[8], int rgb[16][3]) {
    int c[4][3];
    for (int k = 0; k < 2; k++) {
        unsigned v = (unsigned)in[2 * k] | (unsigned)in[2 * k + 1] << 8;
        int r = (int)(v >> 11) & 31, g = (int)(v >> 5) & 63, b = (int)v & 31;
        c[k][0] = r << 3 | r >> 2;
        c[k][1] = g << 2 | g >> 4;
        c[k][2] = b << 3 | b >> 2;
    }
    for (int ch = 0; ch < 3; ch++) {
        c[2][ch] = (2 * c[0][ch] + c[1][ch]) / 3;
        c[3][ch] = (c[0][ch] + 2 * c[1][ch]) / 3;
    }
    uint32_t bits = (uint32_t)in[4] | (uint32_t)in[5] << 8 | (uint32_t)in[6] << 16 | (uint32_t)in[7] << 24;
    for (int i = 0; i < 16; i++)
        for (int ch = 0; ch < 3; ch++) rgb[i][ch] = c[(bits >> (2 * i)) & 3][ch];
}

static unsigned rgb565(const int c[3]) {
    return (unsigned)(c[0] * 31 + 127) / 255 << 11 | (unsigned)(c[1] * 63 + 127) / 255 << 5 | (unsigned)(c[2] * 31 + 127) / 255;
}

/* BC1 colour where a texel of zero colour must stay zero (premultiplied: no glow outside the
 * cloud): when stb_dxt's block gives such a texel colour, the endpoints become the block's
 * largest colour and black, and each texel takes the nearest of the four. */
static void bc1_keep_zeros(const unsigned char rgba[64], unsigned char blk[8]) {
    int dec[16][3], mx[3] = {0, 0, 0};
    bc1_decode(blk, dec);
    bool bleeds = false;
    for (int i = 0; i < 16; i++) {
        bool zero = !rgba[4 * i] && !rgba[4 * i + 1] && !rgba[4 * i + 2];
        bleeds |= zero && (dec[i][0] || dec[i][1] || dec[i][2]);
        for (int c = 0; c < 3; c++) if (rgba[4 * i + c] > mx[c]) mx[c] = rgba[4 * i + c];
    }
    if (!bleeds) return;
    unsigned c0 = rgb565(mx);
    if (c0 == 0) { memset(blk, 0, 8); return; } /* every texel rounds to black */
    blk[0] = (unsigned char)(c0 & 255); blk[1] = (unsigned char)(c0 >> 8);
    blk[2] = 0; blk[3] = 0;
    int pal[4][3];
    int r = (int)(c0 >> 11) & 31, g = (int)(c0 >> 5) & 63, b = (int)c0 & 31;
    pal[0][0] = r << 3 | r >> 2; pal[0][1] = g << 2 | g >> 4; pal[0][2] = b << 3 | b >> 2;
    for (int c = 0; c < 3; c++) { pal[1][c] = 0; pal[2][c] = 2 * pal[0][c] / 3; pal[3][c] = pal[0][c] / 3; }
    uint32_t bits = 0;
    for (int i = 0; i < 16; i++) {
        int best = 1, bd = 1 << 30;
        for (int k = 0; k < 4; k++) {
            int d = 0;
            for (int c = 0; c < 3; c++) d += (rgba[4 * i + c] - pal[k][c]) * (rgba[4 * i + c] - pal[k][c]);
            if (d < bd) { bd = d; best = k; }
        }
        bits |= (uint32_t)best << (2 * i);
    }
    for (int k = 0; k < 4; k++) blk[4 + k] = (unsigned char)(bits >> (8 * k));
}

/* ---- the layer ---- */

static void encode_level(const cu_image *lv, int format, const float inv[3], bool grey, unsigned char *out) {
    int w = lv->width, h = lv->height, bw = (w + 3) / 4, bh = (h + 3) / 4;
    for (int by = 0; by < bh; by++)
        for (int bx = 0; bx < bw; bx++) {
            float lum[16], alpha[16];
            unsigned char rgba[64];
            for (int i = 0; i < 16; i++) {
                int x = bx * 4 + (i & 3), y = by * 4 + (i >> 2);
                if (x >= w) x = w - 1; /* pad by repeating the edge */
                if (y >= h) y = h - 1;
                const float *p = lv->rgba + 4 * ((size_t)y * (size_t)w + (size_t)x);
                float a = p[3] < 0 ? 0 : p[3] > 1 ? 1 : p[3];
                alpha[i] = a * 255.0f;
                if (format == CU_TEXENC_LA_RGTC) {
                    float l = grey ? p[0] : (p[0] + p[1] + p[2]) / 3.0f;
                    float v = l * inv[0];
                    lum[i] = v <= 0 ? 0 : v >= 1 ? 255.0f : v * 255.0f;
                } else {
                    for (int c = 0; c < 3; c++) {
                        float v = p[c] * inv[c];
                        rgba[4 * i + c] = (unsigned char)(v <= 0 ? 0 : v >= 1 ? 255 : lrintf(v * 255.0f));
                    }
                    rgba[4 * i + 3] = (unsigned char)lrintf(alpha[i]);
                }
            }
            unsigned char *blk = out + 16 * ((size_t)by * (size_t)bw + (size_t)bx);
            if (format == CU_TEXENC_LA_RGTC) {
                bc4_block(lum, blk);
                bc4_block(alpha, blk + 8);
            } else {
                stb_compress_dxt_block(blk, rgba, 1, STB_DXT_HIGHQUAL);
                bc4_block(alpha, blk); /* the alpha block with exact 0 and 1 */
                bc1_keep_zeros(rgba, blk + 8);
            }
        }
}

cu_status cu_texenc_encode(const cu_image *img, int format, cu_texenc *out, cu_error *err) {
    memset(out, 0, sizeof *out);
    const bool split = (format & CU_TEXENC_SPLIT) != 0;
    format &= ~CU_TEXENC_SPLIT;
    if (!img || !img->rgba || img->width <= 0 || img->height <= 0 || img->width > 16384 || img->height > 16384 ||
        (format != CU_TEXENC_LA_RGTC && format != CU_TEXENC_BC3)) {
        cu_error_set(err, CU_EXIT_INPUT, "texenc: bad image or format %d", format);
        return CU_EXIT_INPUT;
    }
    int w = img->width, h = img->height;
    size_t n = (size_t)w * (size_t)h;
    bool grey = true;
    double sum[3] = {0}, lsum = 0, ga = 0, ba = 0, aa = 0;
    float lmax = 0, cmax = 0, rmax = 0;
    out->box[0] = w; out->box[1] = h; out->box[2] = -1; out->box[3] = -1;
    for (size_t p = 0; p < n; p++) {
        const float *v = img->rgba + 4 * p;
        grey &= v[0] == v[1] && v[1] == v[2];
        for (int c = 0; c < 3; c++) { sum[c] += v[c]; if (v[c] > cmax) cmax = v[c]; }
        float l = (v[0] + v[1] + v[2]) / 3.0f;
        lsum += l;
        if (v[0] > rmax) rmax = v[0];
        ga += (double)v[1] * v[3];
        ba += (double)v[2] * v[3];
        aa += (double)v[3] * v[3];
        if (l > lmax) lmax = l;
        if (v[0] != 0 || v[1] != 0 || v[2] != 0 || v[3] != 0) {
            int x = (int)(p % (size_t)w), y = (int)(p / (size_t)w);
            if (x < out->box[0]) out->box[0] = x;
            if (x > out->box[2]) out->box[2] = x;
            if (y < out->box[1]) out->box[1] = y;
            out->box[3] = y;
        }
    }
    float inv[3];
    if (format == CU_TEXENC_LA_RGTC && split) { /* the sun's light and alpha exact-ish; sky, ground ∝ alpha */
        float scale = rmax > 1 ? rmax : 1;
        out->decode[0] = scale;
        out->decode[1] = aa > 0 ? (float)(ga / aa) : 0.0f;
        out->decode[2] = aa > 0 ? (float)(ba / aa) : 0.0f;
        out->decode[3] = 2;
        for (int c = 0; c < 3; c++) inv[c] = 1.0f / scale;
        grey = true; /* red = R */
    } else if (format == CU_TEXENC_LA_RGTC) {
        float scale = grey ? (cmax > 1 ? cmax : 1) : (lmax > 1 ? lmax : 1);
        for (int c = 0; c < 3; c++) {
            double chroma = grey || lsum <= 0 ? 1.0 : sum[c] / lsum;
            out->decode[c] = (float)(scale * chroma);
            inv[c] = 1.0f / scale;
        }
        out->decode[3] = 1;
    } else {
        float scale = cmax > 1 ? cmax : 1;
        for (int c = 0; c < 3; c++) { out->decode[c] = scale; inv[c] = 1.0f / scale; }
        out->decode[3] = 0;
    }
    out->format = format;
    out->width = w;
    out->height = h;
    out->levels = cu_texenc_levels(w, h);
    out->bytes = cu_texenc_bytes(format, w, h, 0);
    out->data = malloc(out->bytes);
    if (!out->data) goto oom;
    size_t off = 0;
    cu_image cur = {0}, next = {0};
    for (int l = 0; l < out->levels; l++) {
        const cu_image *lv = img;
        if (l > 0) {
            if (mip_step(l == 1 ? img : &cur, &next)) { cu_image_free(&cur); goto oom; }
            cu_image_free(&cur);
            cur = next;
            memset(&next, 0, sizeof next);
            lv = &cur;
        }
        out->offset[l] = off;
        out->size[l] = cu_texenc_level_bytes(format, w, h, l);
        encode_level(lv, format, inv, grey, out->data + off);
        off += out->size[l];
    }
    cu_image_free(&cur);
    return 0;
oom:
    cu_texenc_free(out);
    cu_error_set(err, CU_EXIT_IO, "texenc: out of memory");
    return CU_EXIT_IO;
}

cu_status cu_texenc_decode(const cu_texenc *e, int level, cu_image *out, cu_error *err) {
    memset(out, 0, sizeof *out);
    if (!e || !e->data || level < 0 || level >= e->levels) {
        cu_error_set(err, CU_EXIT_INPUT, "texenc: no level %d", level);
        return CU_EXIT_INPUT;
    }
    int w = lvl_dim(e->width, level), h = lvl_dim(e->height, level), bw = (w + 3) / 4;
    if (cu_image_alloc(out, w, h)) {
        cu_error_set(err, CU_EXIT_IO, "texenc: out of memory");
        return CU_EXIT_IO;
    }
    const unsigned char *base = e->data + e->offset[level];
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            const unsigned char *blk = base + 16 * ((size_t)(y / 4) * (size_t)bw + (size_t)(x / 4));
            int i = (y & 3) * 4 + (x & 3);
            float *o = out->rgba + 4 * ((size_t)y * (size_t)w + (size_t)x);
            int a[16];
            if (e->format == CU_TEXENC_LA_RGTC) {
                int l[16];
                bc4_decode(blk, l);
                bc4_decode(blk + 8, a);
                if (e->decode[3] > 1.5) { /* split (CU_TEXENC_SPLIT) */
                    o[0] = e->decode[0] * ((float)l[i] / 255.0f);
                    o[1] = e->decode[1] * ((float)a[i] / 255.0f);
                    o[2] = e->decode[2] * ((float)a[i] / 255.0f);
                } else
                    for (int c = 0; c < 3; c++) o[c] = e->decode[c] * ((float)l[i] / 255.0f);
            } else {
                int rgb[16][3];
                bc4_decode(blk, a);
                bc1_decode(blk + 8, rgb);
                for (int c = 0; c < 3; c++) o[c] = e->decode[c] * ((float)rgb[i][c] / 255.0f);
            }
            o[3] = (float)a[i] / 255.0f;
        }
    return 0;
}

void cu_texenc_free(cu_texenc *e) {
    if (!e) return;
    free(e->data);
    memset(e, 0, sizeof *e);
}

/* ---- stored form ---- */

#define PACK_HEADER (8 + 4 * 4 + 4 * 4 + 4 * 4)

static void put32(unsigned char *p, uint32_t v) { for (int k = 0; k < 4; k++) p[k] = (unsigned char)(v >> (8 * k)); }
static uint32_t get32(const unsigned char *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

cu_status cu_texenc_pack(const cu_texenc *e, unsigned char **bytes, size_t *n, cu_error *err) {
    *bytes = NULL;
    *n = 0;
    size_t total = PACK_HEADER + e->bytes;
    unsigned char *b = malloc(total);
    if (!b) {
        cu_error_set(err, CU_EXIT_IO, "texenc: out of memory");
        return CU_EXIT_IO;
    }
    memcpy(b, "CUTEX", 5);
    b[5] = CU_TEXENC_VERSION;
    b[6] = (unsigned char)e->format;
    b[7] = 0;
    unsigned char *p = b + 8;
    put32(p, (uint32_t)e->width); put32(p + 4, (uint32_t)e->height); put32(p + 8, (uint32_t)e->levels);
    put32(p + 12, (uint32_t)e->bytes);
    p += 16;
    for (int k = 0; k < 4; k++) {
        uint32_t v;
        memcpy(&v, &e->decode[k], 4);
        put32(p + 4 * k, v);
    }
    p += 16;
    for (int k = 0; k < 4; k++) put32(p + 4 * k, (uint32_t)e->box[k]);
    p += 16;
    memcpy(p, e->data, e->bytes);
    *bytes = b;
    *n = total;
    return 0;
}

cu_status cu_texenc_unpack(const unsigned char *bytes, size_t n, cu_texenc *out, cu_error *err) {
    memset(out, 0, sizeof *out);
    const char *why = NULL;
    if (!bytes || n < PACK_HEADER || memcmp(bytes, "CUTEX", 5) != 0) why = "not a stored layer";
    else if (bytes[5] != CU_TEXENC_VERSION) why = "another encoder version";
    else if (bytes[6] != CU_TEXENC_LA_RGTC && bytes[6] != CU_TEXENC_BC3) why = "unknown format";
    if (!why) {
        const unsigned char *p = bytes + 8;
        int w = (int)get32(p), h = (int)get32(p + 4), levels = (int)get32(p + 8);
        size_t data = get32(p + 12);
        if (w <= 0 || h <= 0 || w > 16384 || h > 16384) why = "bad size";
        else if (levels != cu_texenc_levels(w, h)) why = "bad level count";
        else if (data != cu_texenc_bytes(bytes[6], w, h, 0) || data != n - PACK_HEADER) why = "bad data size";
        if (!why) {
            out->format = bytes[6];
            out->width = w;
            out->height = h;
            out->levels = levels;
            out->bytes = data;
            p += 16;
            for (int k = 0; k < 4; k++) {
                uint32_t v = get32(p + 4 * k);
                memcpy(&out->decode[k], &v, 4);
                if (!isfinite(out->decode[k]) || out->decode[k] < 0) why = "bad decode";
            }
            p += 16;
            for (int k = 0; k < 4; k++) out->box[k] = (int)get32(p + 4 * k);
            const int *bx = out->box;
            if (bx[0] <= bx[2] && (bx[0] < 0 || bx[2] >= w || bx[1] < 0 || bx[1] > bx[3] || bx[3] >= h)) why = "bad box";
            size_t off = 0;
            for (int l = 0; l < levels; l++) {
                out->offset[l] = off;
                out->size[l] = cu_texenc_level_bytes(out->format, w, h, l);
                off += out->size[l];
            }
            if (!why) {
                out->data = malloc(data);
                if (!out->data) {
                    cu_error_set(err, CU_EXIT_IO, "texenc: out of memory");
                    memset(out, 0, sizeof *out);
                    return CU_EXIT_IO;
                }
                memcpy(out->data, bytes + PACK_HEADER, data);
            }
        }
    }
    if (why) {
        memset(out, 0, sizeof *out);
        cu_error_set(err, CU_EXIT_INPUT, "texenc: %s", why);
        return CU_EXIT_INPUT;
    }
    return 0;
}
