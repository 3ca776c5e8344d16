/* cache_writer.h — the self-describing file contents shared by cu_cache_writer and its test. */
#ifndef CU_CACHE_WRITER_H
#define CU_CACHE_WRITER_H

#include <inttypes.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define CW_HASH_BASE 0x00c0ffee00000000ull
#define CW_HASHES 6
#define CW_MAX_FILES 6
#define CW_MAX_SIZE 49152

static inline unsigned char cw_byte(uint64_t hash, int level, uint32_t seq, int k, size_t i) {
    uint64_t x = hash * 31 + (uint64_t)level * 7 + (uint64_t)seq * 1000003u + (uint64_t)k * 97 + i * 0x9e3779b97f4a7c15ull;
    x ^= x >> 29;
    x *= 0xbf58476d1ce4e5b9ull;
    x ^= x >> 32;
    return (unsigned char)x;
}

/* Header line + body; returns the size. */
static inline size_t cw_make_file(unsigned char *buf, size_t cap, uint64_t hash, int level, uint32_t seq, int k,
                                  int nfiles, size_t body) {
    int h = snprintf((char *)buf, cap, "CW1 %016" PRIx64 " %d %u %d %d %zu\n", hash, level, seq, k, nfiles, body);
    if (h < 0 || (size_t)h + body > cap) return 0;
    for (size_t i = 0; i < body; i++) buf[(size_t)h + i] = cw_byte(hash, level, seq, k, i);
    return (size_t)h + body;
}

/* Parse and check a file; fills seq and nfiles. False when anything disagrees. */
static inline bool cw_check_file(const unsigned char *buf, size_t n, uint64_t hash, int level, int k, uint32_t *seq,
                                 int *nfiles) {
    char head[128];
    size_t hl = 0;
    while (hl < n && hl < sizeof head - 1 && buf[hl] != '\n') hl++;
    if (hl >= n || buf[hl] != '\n') return false;
    memcpy(head, buf, hl);
    head[hl] = 0;
    uint64_t fh;
    int fl, fk, fn;
    unsigned fs;
    size_t body;
    if (sscanf(head, "CW1 %" SCNx64 " %d %u %d %d %zu", &fh, &fl, &fs, &fk, &fn, &body) != 6) return false;
    if (fh != hash || fl != level || fk != k || hl + 1 + body != n) return false;
    for (size_t i = 0; i < body; i++)
        if (buf[hl + 1 + i] != cw_byte(hash, level, fs, k, i)) return false;
    *seq = fs;
    *nfiles = fn;
    return true;
}

#endif
