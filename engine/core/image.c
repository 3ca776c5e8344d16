/* image.c — see image.h. stb_image / stb_image_write come from Debian's compiled libstb, so no
 * *_IMPLEMENTATION is defined here. */
#include "core/image.h"

#include <errno.h>
#include <inttypes.h>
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

static uint32_t be32(const uint8_t *p) {
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | (uint32_t)p[3];
}

/* Bytes of the unfiltered image (one filter byte per row), Adam7 passes counted one by one. */
static uint64_t png_raw_bytes(uint64_t w, uint64_t h, uint64_t bits, bool interlaced) {
    if (!interlaced) return h * (1 + (w * bits + 7) / 8);
    static const int pass[7][4] = {{0, 0, 8, 8}, {4, 0, 8, 8}, {0, 4, 4, 8}, {2, 0, 4, 4},
                                   {0, 2, 2, 4}, {1, 0, 2, 2}, {0, 1, 1, 2}};
    uint64_t total = 0;
    for (int k = 0; k < 7; k++) {
        uint64_t x0 = (uint64_t)pass[k][0], y0 = (uint64_t)pass[k][1], dx = (uint64_t)pass[k][2], dy = (uint64_t)pass[k][3];
        uint64_t pw = w > x0 ? (w - x0 + dx - 1) / dx : 0, ph = h > y0 ? (h - y0 + dy - 1) / dy : 0;
        if (pw && ph) total += ph * (1 + (pw * bits + 7) / 8);
    }
    return total;
}

/* ---- how many bytes a zlib stream inflates to ------------------------------------------------------
 * A deflate decoder (RFC 1950/1951) that only counts: literals and match lengths are added up and
 * distances are skipped, so no window and no output buffer are needed. It stops as soon as the
 * count passes a limit, which is what lets cu_png_check refuse a zlib bomb before stb inflates it.
 * Lenient where stb is (incomplete Huffman codes, the Adler-32 is not read): it must never refuse
 * what an encoder writes; stb still does the real decoding. */
typedef struct zin {
    const uint8_t *p;
    size_t n, pos;
    uint32_t bitbuf;
    int bitcnt;
    bool over; /* read past the end */
} zin;

static int zbits(zin *z, int need) {
    uint32_t val = z->bitbuf;
    while (z->bitcnt < need) {
        if (z->pos >= z->n) {
            z->over = true;
            return 0;
        }
        val |= (uint32_t)z->p[z->pos++] << z->bitcnt;
        z->bitcnt += 8;
    }
    z->bitbuf = need < 32 ? val >> need : 0;
    z->bitcnt -= need;
    return (int)(val & ((1u << need) - 1u));
}

#define ZFAST 9 /* codes up to this long are looked up in one step */

typedef struct zhuff {
    short count[16];       /* codes of each length */
    short symbol[288];     /* symbols ordered by code */
    uint16_t fast[1 << ZFAST]; /* next ZFAST stream bits -> length << 9 | symbol, 0: longer code */
} zhuff;

/* Canonical Huffman table from code lengths; -1 when over-subscribed (no encoder writes that). */
static int zbuild(zhuff *h, const short *length, int n) {
    memset(h->count, 0, sizeof h->count);
    memset(h->fast, 0, sizeof h->fast);
    for (int s = 0; s < n; s++) h->count[length[s]]++;
    if (h->count[0] == n) return 0;
    int left = 1;
    for (int len = 1; len < 16; len++) {
        left = (left << 1) - h->count[len];
        if (left < 0) return -1;
    }
    short offs[16];
    offs[1] = 0;
    for (int len = 1; len < 15; len++) offs[len + 1] = (short)(offs[len] + h->count[len]);
    for (int s = 0; s < n; s++)
        if (length[s]) h->symbol[offs[length[s]]++] = (short)s;
    /* The short codes: canonical code values, bit-reversed (the stream is read from bit 0). */
    int next[16];
    for (int len = 1, c = 0; len < 16; len++) { /* the first code of each length */
        next[len] = c;
        c = (c + h->count[len]) << 1;
    }
    for (int s = 0; s < n; s++) {
        int len = length[s];
        if (!len) continue;
        int c = next[len]++;
        if (len > ZFAST) continue;
        int r = 0;
        for (int b = 0; b < len; b++) r |= ((c >> b) & 1) << (len - 1 - b);
        for (int k = r; k < (1 << ZFAST); k += 1 << len) h->fast[k] = (uint16_t)(len << 9 | s);
    }
    return 0;
}

/* Deflate's Huffman codes are read one bit at a time, first bit the code's top bit; the short
 * ones (almost all) come from the table in one step. */
static int zdecode(zin *z, const zhuff *h) {
    while (z->bitcnt <= 24 && z->pos < z->n) {
        z->bitbuf |= (uint32_t)z->p[z->pos++] << z->bitcnt;
        z->bitcnt += 8;
    }
    if (z->bitcnt >= ZFAST) {
        unsigned e = h->fast[z->bitbuf & ((1u << ZFAST) - 1)];
        if (e) {
            int len = (int)(e >> 9);
            z->bitbuf >>= len;
            z->bitcnt -= len;
            return (int)(e & 511);
        }
    }
    int code = 0, first = 0, index = 0;
    for (int len = 1; len < 16; len++) {
        code |= zbits(z, 1);
        if (z->over) return -1;
        int count = h->count[len];
        if (code - count < first) return h->symbol[index + (code - first)];
        index += count;
        first = (first + count) << 1;
        code <<= 1;
    }
    return -1;
}

/* Symbols of one Huffman block: 0 end of block, 1 past the limit, -1 bad data. */
static int zblock(zin *z, const zhuff *lit, const zhuff *dist, uint64_t *out, uint64_t limit) {
    static const short lbase[29] = {3,  4,  5,  6,  7,  8,  9,  10, 11,  13,  15,  17,  19,  23, 27,
                                    31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258};
    static const short lext[29] = {0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0};
    static const short dext[30] = {0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13};
    for (;;) {
        int sym = zdecode(z, lit);
        if (sym < 0) return -1;
        if (sym < 256) {
            *out += 1;
        } else if (sym == 256) {
            return 0;
        } else {
            sym -= 257;
            if (sym >= 29) return -1;
            int len = lbase[sym] + zbits(z, lext[sym]);
            int d = zdecode(z, dist);
            if (d < 0 || d >= 30) return -1;
            zbits(z, dext[d]); /* the distance itself does not change the size */
            *out += (uint64_t)len;
        }
        if (z->over) return -1;
        if (*out > limit) return 1;
    }
}

/* The fixed codes of block type 1, built once. */
static zhuff g_fixed_lit, g_fixed_dist;
static pthread_once_t g_fixed_once = PTHREAD_ONCE_INIT;
static void build_fixed(void) {
    short l[288];
    for (int s = 0; s < 288; s++) l[s] = (short)(s < 144 ? 8 : s < 256 ? 9 : s < 280 ? 7 : 8);
    zbuild(&g_fixed_lit, l, 288);
    for (int s = 0; s < 30; s++) l[s] = 5;
    zbuild(&g_fixed_dist, l, 30);
}

/* Bytes the zlib stream p[n] inflates to into *size: 0 (complete stream within limit), 1 (more
 * than limit: stopped there), -1 (not a zlib/deflate stream). */
static int zlib_inflated_size(const uint8_t *p, size_t n, uint64_t limit, uint64_t *size) {
    *size = 0;
    if (n < 2 || (p[0] & 15) != 8 || (p[0] >> 4) > 7 || ((p[0] << 8) | p[1]) % 31 != 0 || (p[1] & 32)) return -1;
    zin z = {.p = p + 2, .n = n - 2};
    int last;
    do {
        last = zbits(&z, 1);
        int type = zbits(&z, 2);
        if (z.over) return -1;
        int r;
        if (type == 0) { /* stored: LEN, NLEN, then LEN bytes, from the next byte boundary */
            z.bitcnt -= z.bitcnt & 7;
            z.pos -= (size_t)(z.bitcnt / 8); /* whole bytes read ahead go back to the stream */
            z.bitbuf = 0;
            z.bitcnt = 0;
            if (z.n - z.pos < 4) return -1;
            unsigned len = (unsigned)z.p[z.pos] | (unsigned)z.p[z.pos + 1] << 8;
            unsigned nlen = (unsigned)z.p[z.pos + 2] | (unsigned)z.p[z.pos + 3] << 8;
            z.pos += 4;
            if ((len ^ 0xffffu) != nlen || z.n - z.pos < len) return -1;
            z.pos += len;
            *size += len;
            r = *size > limit ? 1 : 0;
        } else if (type == 1) {
            pthread_once(&g_fixed_once, build_fixed);
            r = zblock(&z, &g_fixed_lit, &g_fixed_dist, size, limit);
        } else if (type == 2) {
            static const short order[19] = {16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15};
            int nlen = zbits(&z, 5) + 257, ndist = zbits(&z, 5) + 1, ncode = zbits(&z, 4) + 4;
            if (z.over || nlen > 286 || ndist > 30) return -1;
            short lengths[320] = {0};
            for (int i = 0; i < ncode; i++) lengths[order[i]] = (short)zbits(&z, 3);
            zhuff lc, lit, dist;
            if (z.over || zbuild(&lc, lengths, 19) < 0) return -1;
            int index = 0;
            while (index < nlen + ndist) {
                int sym = zdecode(&z, &lc);
                if (sym < 0) return -1;
                if (sym < 16) {
                    lengths[index++] = (short)sym;
                    continue;
                }
                short rep = 0;
                int times;
                if (sym == 16) {
                    if (index == 0) return -1;
                    rep = lengths[index - 1];
                    times = 3 + zbits(&z, 2);
                } else if (sym == 17) {
                    times = 3 + zbits(&z, 3);
                } else {
                    times = 11 + zbits(&z, 7);
                }
                if (z.over || index + times > nlen + ndist) return -1;
                while (times--) lengths[index++] = rep;
            }
            if (lengths[256] == 0 || zbuild(&lit, lengths, nlen) < 0 || zbuild(&dist, lengths + nlen, ndist) < 0)
                return -1;
            r = zblock(&z, &lit, &dist, size, limit);
        } else {
            return -1;
        }
        if (r) return r;
    } while (!last);
    return 0;
}

uint64_t cu_png_max_file_bytes(uint64_t raw) { return raw + raw / 8 + 4096 + (16u << 20); /* + ancillary chunks */ }

cu_status cu_png_check(const uint8_t *d, size_t n, int *w, int *h, uint64_t *raw, char *why, size_t cap) {
    static const uint8_t sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
#define PNG_BAD(...)                        \
    do {                                    \
        snprintf(why, cap, __VA_ARGS__);    \
        return CU_EXIT_INPUT;               \
    } while (0)
    if (n < 8 + 25 || memcmp(d, sig, 8) != 0) PNG_BAD("not a PNG file");
    if (be32(d + 8) != 13 || memcmp(d + 12, "IHDR", 4) != 0) PNG_BAD("the first chunk is not a 13-byte IHDR");
    uint32_t W = be32(d + 16), H = be32(d + 20);
    int depth = d[24], ctype = d[25], interlace = d[28];
    if (W == 0 || H == 0 || W > CU_PNG_MAX_SIDE || H > CU_PNG_MAX_SIDE)
        PNG_BAD("%" PRIu32 "x%" PRIu32 " pixels: each side must be in [1, %d]", W, H, CU_PNG_MAX_SIDE);
    if ((uint64_t)W * H > CU_PNG_MAX_PIXELS)
        PNG_BAD("%" PRIu32 "x%" PRIu32 " is more than the limit of %" PRIu64 " pixels", W, H, (uint64_t)CU_PNG_MAX_PIXELS);
    int ch = ctype == 0 ? 1 : ctype == 2 ? 3 : ctype == 3 ? 1 : ctype == 4 ? 2 : ctype == 6 ? 4 : 0;
    if (!ch || (depth != 1 && depth != 2 && depth != 4 && depth != 8 && depth != 16) || interlace > 1)
        PNG_BAD("IHDR colour type %d, bit depth %d, interlace %d is not a PNG format", ctype, depth, interlace);
    uint64_t rb = png_raw_bytes(W, H, (uint64_t)depth * (uint64_t)ch, interlace == 1);
    uint64_t idat = 0;
    size_t p = 8;
    bool end = false;
    while (!end) {
        if (n - p < 12) PNG_BAD("truncated: the file ends inside a chunk header (no IEND)");
        uint32_t len = be32(d + p);
        if (len > 0x7fffffffu || (uint64_t)len > (uint64_t)(n - p - 12))
            PNG_BAD("a chunk at byte %zu claims %" PRIu32 " bytes, more than the file holds", p, len);
        if (!memcmp(d + p + 4, "IDAT", 4)) idat += len;
        end = !memcmp(d + p + 4, "IEND", 4);
        p += 12 + (size_t)len;
    }
    if (idat > rb + rb / 8 + 4096)
        PNG_BAD("%" PRIu64 " bytes of image data for a %" PRIu32 "x%" PRIu32 " image of %" PRIu64
                " bytes unfiltered: more than any encoder writes",
                idat, W, H, rb);
    /* What the IDAT data inflates to, counted without keeping it: stb would grow its buffer to
     * all of it (up to 2 GiB). An image needs exactly rb bytes; a little slack for encoders that
     * pad. */
    uint8_t *z = malloc(idat ? (size_t)idat : 1);
    if (!z) PNG_BAD("out of memory for %" PRIu64 " bytes of image data", idat);
    size_t zn = 0;
    for (size_t q = 8; q + 12 <= n;) {
        uint32_t len = be32(d + q);
        if (!memcmp(d + q + 4, "IDAT", 4)) {
            memcpy(z + zn, d + q + 8, len);
            zn += len;
        }
        if (!memcmp(d + q + 4, "IEND", 4)) break;
        q += 12 + (size_t)len;
    }
    uint64_t inflated = 0, zlimit = rb + 4096;
    int zr = zlib_inflated_size(z, zn, zlimit, &inflated);
    free(z);
    if (zr > 0)
        PNG_BAD("the image data inflates to more than %" PRIu64 " bytes, for a %" PRIu32 "x%" PRIu32
                " image of %" PRIu64 " bytes unfiltered",
                zlimit, W, H, rb);
    if (zr < 0) PNG_BAD("the image data is not a zlib stream");
#undef PNG_BAD
    *w = (int)W;
    *h = (int)H;
    if (raw) *raw = rb;
    return 0;
}

cu_status cu_image_read_png(cu_image *img, const char *path, cu_error *err) {
    img->width = img->height = 0;
    img->rgba = NULL;
    /* The header first: it tells how large a sane file of this image can be. */
    uint8_t head[33];
    FILE *f = fopen(path, "rb");
    size_t hn = f ? fread(head, 1, sizeof head, f) : 0;
    if (f) fclose(f);
    if (!f) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: cannot read PNG: %s", path, strerror(errno));
        return CU_EXIT_INPUT;
    }
    uint64_t limit = (uint64_t)CU_PNG_MAX_PIXELS * 8 + (64u << 20); /* until the header is known */
    if (hn == sizeof head && be32(head + 8) == 13 && !memcmp(head + 12, "IHDR", 4)) {
        uint64_t W = be32(head + 16), H = be32(head + 20);
        if (W <= CU_PNG_MAX_SIDE && H <= CU_PNG_MAX_SIDE) limit = cu_png_max_file_bytes(png_raw_bytes(W, H, 64, true));
    }
    size_t n = 0;
    cu_error re = {0};
    uint8_t *data = (uint8_t *)cu_read_file(path, &n, (size_t)limit, &re);
    if (!data) {
        cu_status st = re.status ? re.status : CU_EXIT_INPUT;
        cu_error_set(err, st, "%s (reading a PNG)", re.msg); /* re.msg names the file */
        return st;
    }
    int w, h, nc;
    char why[256];
    if (cu_png_check(data, n, &w, &h, NULL, why, sizeof why)) {
        free(data);
        cu_error_set(err, CU_EXIT_INPUT, "%s: refused PNG: %s", path, why);
        return CU_EXIT_INPUT;
    }
    unsigned char *px = stbi_load_from_memory(data, (int)n, &w, &h, &nc, 4);
    free(data);
    if (!px) {
        const char *r = stbi_failure_reason();
        cu_error_set(err, CU_EXIT_INPUT, "%s: cannot read PNG: %s", path, r && *r ? r : "corrupt data");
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
