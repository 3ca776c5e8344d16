/* test_cache.c — the disk cache (engine/assets/disk_cache.h) and the --log-json events.
 *
 * Round trip, detection of every kind of damage (truncated file, flipped byte, missing record,
 * missing file, malformed record, a record naming files outside its folder), progressive levels,
 * LRU garbage collection under a byte budget, stale-temporary cleaning, and fault injection
 * (docs/reliability.md): for every n the n-th write/rename/fsync/mkdir of a put fails, and the cache holds
 * the old version or the new one, never a mix, with status 3 reported. */
#include "tests/test.h"

#include <cjson/cJSON.h>
#include <dirent.h>
#include <errno.h>
#include <inttypes.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "assets/disk_cache.h"
#include "assets/events.h"
#include "core/util.h"


/* Deterministic content of file k of version v (sizes differ per file and version). */
static size_t make_content(unsigned char *buf, size_t cap, int v, int k) {
    size_t n = (size_t)(1000 + 37 * k + 13 * (v % 50));
    if (n > cap) n = cap;
    uint32_t s = (uint32_t)(v * 7919 + k * 104729 + 1);
    for (size_t i = 0; i < n; i++) {
        s = s * 1664525u + 1013904223u;
        buf[i] = (unsigned char)(s >> 24);
    }
    return n;
}

static cu_status put_version(cu_disk_cache *dc, uint64_t hash, int level, int v, int nfiles, cu_error *err) {
    static unsigned char bufs[8][4096];
    cu_cache_file files[8];
    static char names[8][16];
    for (int k = 0; k < nfiles; k++) {
        snprintf(names[k], sizeof names[k], "view_%d.png", k);
        files[k] = (cu_cache_file){.name = names[k], .data = bufs[k], .size = make_content(bufs[k], 4096, v, k)};
    }
    return cu_disk_cache_put(dc, hash, level, files, nfiles, err);
}

/* Which version the entry holds: -1 miss, -2 a mix or wrong content, else v. */
static int held_version(cu_disk_cache *dc, uint64_t hash, int level, int nfiles, const int *candidates, int nc) {
    cu_cache_entry e;
    cu_cache_result r = cu_disk_cache_get(dc, hash, level, &e);
    if (r != CU_CACHE_HIT) return -1;
    int found = -2;
    for (int c = 0; c < nc && found == -2; c++) {
        int v = candidates[c];
        bool all = e.file_count == nfiles;
        for (int k = 0; all && k < nfiles; k++) {
            unsigned char want[4096];
            size_t wn = make_content(want, sizeof want, v, k);
            char p[2048], name[32]; /* "view_%d.png" of any int */
            snprintf(name, sizeof name, "view_%d.png", k);
            cu_cache_entry_path(&e, name, p, sizeof p);
            size_t n = 0;
            char *got = cu_read_file(p, &n, 1 << 20, NULL);
            all = got && n == wn && memcmp(got, want, n) == 0;
            free(got);
        }
        if (all) found = v;
    }
    cu_cache_entry_free(&e);
    return found;
}

static int count_dir_entries(const char *dir, const char *containing) {
    DIR *dh = opendir(dir);
    if (!dh) return -1;
    int n = 0;
    struct dirent *de;
    while ((de = readdir(dh)))
        if (de->d_name[0] != '.' && (!containing || strstr(de->d_name, containing))) n++;
    closedir(dh);
    return n;
}

static void data_file_path(cu_disk_cache *dc, uint64_t hash, int level, const char *name, char *dst, size_t cap) {
    cu_cache_entry e;
    bool q = cu_disk_cache_query_desc(dc).quiet;
    (void)q;
    CHECK(cu_disk_cache_get(dc, hash, level, &e) == CU_CACHE_HIT);
    cu_cache_entry_path(&e, name, dst, cap);
    cu_cache_entry_free(&e);
}

TEST(cache, round_trip) {
    char dir[1024];
    cu_test_scratch(dir, sizeof dir, "rt");
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    CHECK(dc != NULL);
    if (!dc) return;
    const uint64_t h = 0x0123456789abcdefull;
    CHECK(cu_disk_cache_get(dc, h, CU_CACHE_FULL, &(cu_cache_entry){0}) == CU_CACHE_MISS);
    CHECK_EQ_INT(put_version(dc, h, CU_CACHE_FULL, 1, 3, &err), 0);
    int c1[] = {1};
    CHECK_EQ_INT(held_version(dc, h, CU_CACHE_FULL, 3, c1, 1), 1);
    /* A file copied from a path, too. */
    char src[1100];
    snprintf(src, sizeof src, "%s/src.bin", cu_test_tmpdir());
    CHECK_EQ_INT(cu_write_file_atomic(src, "hello", 5, &err), 0);
    CHECK_EQ_INT(cu_disk_cache_put(dc, h + 1, 0, (cu_cache_file[]){{.name = "a.txt", .path = src}}, 1, &err), 0);
    cu_cache_entry e;
    CHECK(cu_disk_cache_get(dc, h + 1, 0, &e) == CU_CACHE_HIT);
    CHECK_EQ_INT(e.file_count, 1);
    CHECK_EQ_INT(e.files[0].size, 5);
    CHECK(e.files[0].checksum == cu_cache_fnv1a64("hello", 5, CU_CACHE_FNV_OFFSET));
    void *bytes = NULL;
    size_t nb = 0;
    CHECK_EQ_INT(cu_cache_entry_read(&e, "a.txt", &bytes, &nb, &err), 0);
    CHECK(nb == 5 && bytes && memcmp(bytes, "hello", 5) == 0);
    free(bytes);
    CHECK_EQ_INT(cu_cache_entry_read(&e, "b.txt", &bytes, &nb, &err), 2);
    /* Damaged after the get: the verified read refuses it. */
    char ap[2048];
    cu_cache_entry_path(&e, "a.txt", ap, sizeof ap);
    CHECK_EQ_INT(cu_write_file_atomic(ap, "jello", 5, &err), 0);
    CHECK_EQ_INT(cu_cache_entry_read(&e, "a.txt", &bytes, &nb, &err), 3);
    CHECK(bytes == NULL);
    cu_cache_entry_free(&e);
    CHECK_EQ_INT(cu_disk_cache_get(dc, h + 1, 0, &e), CU_CACHE_CORRUPT);
    CHECK_EQ_INT(cu_disk_cache_put(dc, h + 1, 0, (cu_cache_file[]){{.name = "a.txt", .path = src}}, 1, &err), 0);
    /* Replacing keeps exactly one data folder per entry. */
    CHECK_EQ_INT(put_version(dc, h, CU_CACHE_FULL, 2, 3, &err), 0);
    int c2[] = {1, 2};
    CHECK_EQ_INT(held_version(dc, h, CU_CACHE_FULL, 3, c2, 2), 2);
    CHECK_EQ_INT(count_dir_entries(dir, NULL), 4); /* 2 records + 2 data folders */
    cu_disk_cache_stats s = cu_disk_cache_query_stats(dc);
    CHECK_EQ_INT(s.entries, 2);
    CHECK_EQ_INT(s.puts, 4);
    CHECK_EQ_INT(s.misses, 2); /* the first lookup and the corrupt one */
    CHECK_EQ_INT(s.corrupt, 1);
    CHECK_EQ_INT(s.hits, 3);
    /* Bad input is refused with status 2, nothing written. */
    CHECK_EQ_INT(cu_disk_cache_put(dc, h, 0, (cu_cache_file[]){{.name = "../x", .data = "a", .size = 1}}, 1, &err), 2);
    CHECK_EQ_INT(cu_disk_cache_put(dc, h, 9, (cu_cache_file[]){{.name = "x", .data = "a", .size = 1}}, 1, &err), 2);
    CHECK_EQ_INT(cu_disk_cache_put(dc, h, 0,
                                   (cu_cache_file[]){{.name = "x", .data = "a", .size = 1}, {.name = "x", .data = "b", .size = 1}},
                                   2, &err),
                 2);
    CHECK_EQ_INT(count_dir_entries(dir, NULL), 4);
    /* The folder removed under a running program: the next put makes it again. */
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    CHECK(system(cmd) == 0);
    CHECK_EQ_INT(cu_disk_cache_get(dc, h, CU_CACHE_FULL, &e), CU_CACHE_MISS);
    CHECK_EQ_INT(put_version(dc, h, CU_CACHE_FULL, 2, 3, &err), 0);
    CHECK_EQ_INT(cu_disk_cache_put(dc, h + 1, 0, (cu_cache_file[]){{.name = "a.txt", .path = src}}, 1, &err), 0);
    /* Reopen: the entries are counted. */
    cu_disk_cache_close(dc);
    dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    CHECK_EQ_INT(cu_disk_cache_query_stats(dc).entries, 2);
    CHECK_EQ_INT(held_version(dc, h, CU_CACHE_FULL, 3, c2, 2), 2);
    cu_disk_cache_close(dc);
}

TEST(cache, default_dir) {
    char *old = getenv("XDG_CACHE_HOME") ? strdup(getenv("XDG_CACHE_HOME")) : NULL;
    char d[1024];
    setenv("XDG_CACHE_HOME", "/some/where", 1);
    cu_disk_cache_default_dir(d, sizeof d);
    CHECK_STR(d, "/some/where/cumulus");
    unsetenv("XDG_CACHE_HOME");
    char *home = getenv("HOME");
    cu_disk_cache_default_dir(d, sizeof d);
    if (home && home[0] == '/') {
        char want[1024];
        snprintf(want, sizeof want, "%s/.cache/cumulus", home);
        CHECK_STR(d, want);
    }
    if (old) setenv("XDG_CACHE_HOME", old, 1);
    free(old);
}

typedef enum damage { TRUNCATE, FLIP, NO_RECORD, NO_FILE, BAD_RECORD, ESCAPE, WRONG_HASH } damage;

static void damage_case(damage kind, cu_cache_result expect) {
    char dir[1024];
    char name[32];
    snprintf(name, sizeof name, "damage%d", (int)kind);
    cu_test_scratch(dir, sizeof dir, name);
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    if (!dc) {
        CHECK(dc != NULL);
        return;
    }
    const uint64_t h = 0xfeedfacecafebeefull;
    CHECK_EQ_INT(put_version(dc, h, 0, 5, 3, &err), 0);
    char p[2048], rec[2048];
    data_file_path(dc, h, 0, "view_1.png", p, sizeof p);
    snprintf(rec, sizeof rec, "%s/%016" PRIx64 "_0.json", dir, h);
    size_t n = 0;
    char *data = cu_read_file(p, &n, 1 << 20, NULL);
    CHECK(data != NULL);
    switch (kind) {
    case TRUNCATE: CHECK(truncate(p, (off_t)n - 1) == 0); break;
    case FLIP:
        data[n / 2] ^= 0x10;
        CHECK(cu_write_file_atomic(p, data, n, &err) == 0);
        break;
    case NO_RECORD: CHECK(unlink(rec) == 0); break;
    case NO_FILE: CHECK(unlink(p) == 0); break;
    case BAD_RECORD: {
        size_t rn = 0;
        char *r = cu_read_file(rec, &rn, 1 << 20, NULL);
        CHECK(r && cu_write_file_atomic(rec, r, rn / 2, &err) == 0);
        free(r);
        break;
    }
    case ESCAPE: {
        size_t rn = 0;
        char *r = cu_read_file(rec, &rn, 1 << 20, NULL);
        char *at = r ? strstr(r, "view_1.png") : NULL;
        CHECK(at != NULL);
        if (at) memcpy(at, "../x/1.png", 10); /* same length: only the name is wrong */
        CHECK(r && cu_write_file_atomic(rec, r, rn, &err) == 0);
        free(r);
        break;
    }
    case WRONG_HASH: {
        char rec2[2048];
        snprintf(rec2, sizeof rec2, "%s/%016" PRIx64 "_0.json", dir, h ^ 1);
        CHECK(rename(rec, rec2) == 0);
        break;
    }
    }
    free(data);
    uint64_t asked = kind == WRONG_HASH ? (h ^ 1) : h;
    cu_test_capture_begin();
    cu_cache_entry e;
    cu_cache_result r = cu_disk_cache_get(dc, asked, 0, &e);
    cu_test_capture_end();
    CHECK_EQ_INT(r, expect);
    CHECK(e.files == NULL && e.file_count == 0); /* never returned */
    if (expect == CU_CACHE_CORRUPT) {
        CHECK_MSG(strstr(cu_test_capture_text(), "corrupt entry") != NULL, "log: %s", cu_test_capture_text());
        CHECK_EQ_INT(cu_disk_cache_query_stats(dc).corrupt, 1);
        /* Removed: the next lookup is a plain miss, and nothing of the entry is left. */
        CHECK_EQ_INT(cu_disk_cache_get(dc, asked, 0, &e), CU_CACHE_MISS);
    }
    cu_disk_cache_clean(dc);
    if (kind != WRONG_HASH) CHECK_EQ_INT(count_dir_entries(dir, NULL), 0);
    /* A rebake puts it back. */
    CHECK_EQ_INT(put_version(dc, h, 0, 6, 3, &err), 0);
    int c[] = {6};
    CHECK_EQ_INT(held_version(dc, h, 0, 3, c, 1), 6);
    cu_disk_cache_close(dc);
}

TEST(cache, truncated_file_is_detected) { damage_case(TRUNCATE, CU_CACHE_CORRUPT); }
TEST(cache, flipped_byte_is_detected) { damage_case(FLIP, CU_CACHE_CORRUPT); }
TEST(cache, missing_record_is_a_miss) { damage_case(NO_RECORD, CU_CACHE_MISS); }
TEST(cache, missing_file_is_detected) { damage_case(NO_FILE, CU_CACHE_CORRUPT); }
TEST(cache, truncated_record_is_detected) { damage_case(BAD_RECORD, CU_CACHE_CORRUPT); }
TEST(cache, record_escaping_its_folder_is_refused) { damage_case(ESCAPE, CU_CACHE_CORRUPT); }
TEST(cache, record_of_another_hash_is_refused) { damage_case(WRONG_HASH, CU_CACHE_CORRUPT); }

TEST(cache, parse_record_never_crashes) {
    const char *bad[] = {"", "{", "[]", "null", "{\"layout\":1}", "{\"layout\":1,\"format\":1,\"hash\":\"zz\"}",
                         "{\"layout\":1,\"format\":1,\"hash\":\"0000000000000001\",\"level\":0,\"data\":\"0000000000000001_0.5-1\",\"files\":[]}",
                         "{\"layout\":1,\"format\":1,\"hash\":\"0000000000000001\",\"level\":0,\"data\":\"../../etc\",\"files\":[{}]}",
                         "{\"layout\":1,\"format\":1,\"hash\":\"0000000000000001\",\"level\":0,\"data\":\"0000000000000001_0.5-1\",\"files\":[{\"name\":\"a\",\"size\":-1,\"fnv1a64\":\"0000000000000000\"}]}"};
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        cu_cache_entry e;
        char dd[128];
        cu_error err;
        CHECK_EQ_INT(cu_disk_cache_parse_record(bad[i], strlen(bad[i]), &e, dd, sizeof dd, &err), 2);
        CHECK(e.files == NULL);
    }
    const char *good = "{\"layout\":1,\"format\":3,\"hash\":\"0000000000000001\",\"level\":1,\"data\":\"0000000000000001_1.5-1\","
                       "\"files\":[{\"name\":\"a.png\",\"size\":12,\"fnv1a64\":\"00000000000000ff\"}]}";
    cu_cache_entry e;
    char dd[128];
    cu_error err;
    CHECK_EQ_INT(cu_disk_cache_parse_record(good, strlen(good), &e, dd, sizeof dd, &err), 0);
    CHECK_EQ_INT(e.level, 1);
    CHECK_EQ_INT(e.format, 3);
    CHECK_EQ_INT(e.files[0].size, 12);
    CHECK_EQ_INT(e.files[0].checksum, 255);
    CHECK_STR(dd, "0000000000000001_1.5-1");
    cu_cache_entry_free(&e);
    /* Random mutations of the good record: any result, never a crash (ASan watches). */
    uint32_t s = 12345;
    size_t gl = strlen(good);
    char buf[512];
    for (int it = 0; it < 3000; it++) {
        memcpy(buf, good, gl);
        for (int m = 0; m < 3; m++) {
            s = s * 1664525u + 1013904223u;
            buf[(s >> 8) % gl] = (char)(s >> 24);
        }
        if (cu_disk_cache_parse_record(buf, gl, &e, dd, sizeof dd, &err) == 0) cu_cache_entry_free(&e);
    }
}

TEST(cache, levels_for_progressive_bakes) {
    char dir[1024];
    cu_test_scratch(dir, sizeof dir, "levels");
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    const uint64_t h = 42;
    CHECK_EQ_INT(cu_disk_cache_levels(dc, h), 0);
    CHECK_EQ_INT(put_version(dc, h, CU_CACHE_PREVIEW, 1, 2, &err), 0);
    CHECK_EQ_INT(cu_disk_cache_levels(dc, h), 1u << CU_CACHE_PREVIEW);
    CHECK_EQ_INT(cu_disk_cache_get(dc, h, CU_CACHE_FULL, &(cu_cache_entry){0}), CU_CACHE_MISS);
    CHECK_EQ_INT(put_version(dc, h, CU_CACHE_FULL, 2, 2, &err), 0);
    CHECK_EQ_INT(cu_disk_cache_levels(dc, h), (1u << CU_CACHE_PREVIEW) | (1u << CU_CACHE_FULL));
    int c[] = {1, 2};
    CHECK_EQ_INT(held_version(dc, h, CU_CACHE_PREVIEW, 2, c, 2), 1);
    CHECK_EQ_INT(held_version(dc, h, CU_CACHE_FULL, 2, c, 2), 2);
    cu_cache_entry e;
    CHECK_EQ_INT(cu_disk_cache_get_best(dc, h, &e), CU_CACHE_HIT);
    CHECK_EQ_INT(e.level, CU_CACHE_FULL);
    cu_cache_entry_free(&e);
    /* The full level damaged: the preview is what is left to show. */
    char p[2048];
    data_file_path(dc, h, CU_CACHE_FULL, "view_0.png", p, sizeof p);
    CHECK(truncate(p, 10) == 0);
    CHECK_EQ_INT(cu_disk_cache_get_best(dc, h, &e), CU_CACHE_HIT);
    CHECK_EQ_INT(e.level, CU_CACHE_PREVIEW);
    cu_cache_entry_free(&e);
    CHECK_EQ_INT(cu_disk_cache_levels(dc, h), 1u << CU_CACHE_PREVIEW);
    CHECK_EQ_INT(cu_disk_cache_get_best(dc, h + 1, &e), CU_CACHE_MISS);
    CHECK_EQ_INT(put_version(dc, h, CU_CACHE_FULL, 2, 2, &err), 0);
    CHECK(cu_disk_cache_remove(dc, h, CU_CACHE_PREVIEW));
    CHECK(!cu_disk_cache_remove(dc, h, CU_CACHE_PREVIEW));
    CHECK_EQ_INT(cu_disk_cache_levels(dc, h), 1u << CU_CACHE_FULL);
    cu_disk_cache_close(dc);
}

static uint64_t disk_bytes(const char *dir) {
    /* Every regular file under dir (records + data folders). */
    uint64_t total = 0;
    DIR *dh = opendir(dir);
    if (!dh) return 0;
    struct dirent *de;
    char p[2048];
    while ((de = readdir(dh))) {
        if (de->d_name[0] == '.') continue;
        snprintf(p, sizeof p, "%s/%s", dir, de->d_name);
        struct stat sb;
        if (stat(p, &sb) != 0) continue;
        if (S_ISDIR(sb.st_mode)) total += disk_bytes(p);
        else total += (uint64_t)sb.st_size;
    }
    closedir(dh);
    return total;
}

TEST(cache, gc_keeps_the_budget_lru) {
    char dir[1024];
    cu_test_scratch(dir, sizeof dir, "gc");
    cu_error err;
    /* One entry of 3 files is about 3.1-3.8 kB; a budget of 20 kB holds about 5. */
    const uint64_t budget = 20000;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .max_bytes = budget, .quiet = true}, &err);
    CHECK_EQ_INT(put_version(dc, 1000, 0, 0, 3, &err), 0);
    for (int i = 1; i < 30; i++) {
        CHECK_EQ_INT(put_version(dc, 1000 + (uint64_t)i, 0, i, 3, &err), 0);
        /* Entry 1000 is used after every put, so it is the most recently used but one. */
        cu_cache_entry e;
        CHECK_MSG(cu_disk_cache_get(dc, 1000, 0, &e) == CU_CACHE_HIT, "entry 1000 evicted at put %d", i);
        cu_cache_entry_free(&e);
        uint64_t on_disk = disk_bytes(dir);
        CHECK_MSG(on_disk <= budget, "put %d: %llu bytes on disk > %llu", i, (unsigned long long)on_disk,
                  (unsigned long long)budget);
        CHECK(cu_disk_cache_query_stats(dc).bytes <= budget);
    }
    cu_disk_cache_stats s = cu_disk_cache_query_stats(dc);
    CHECK(s.evictions >= 20);
    CHECK(s.entries >= 4 && s.entries <= 6);
    /* The newest one is there, the old unused ones are gone. */
    CHECK_EQ_INT(cu_disk_cache_levels(dc, 1029), 1);
    CHECK_EQ_INT(cu_disk_cache_levels(dc, 1001), 0);
    /* Explicit gc to a smaller budget. */
    uint64_t freed = cu_disk_cache_gc(dc, 8000);
    CHECK(freed > 0);
    CHECK(disk_bytes(dir) <= 8000);
    CHECK_EQ_INT(cu_disk_cache_levels(dc, 1000), 1); /* still the most recently used of the two */
    cu_disk_cache_close(dc);
}

TEST(cache, stale_temporaries_are_cleaned) {
    char dir[1024];
    cu_test_scratch(dir, sizeof dir, "stale");
    CHECK(cu_mkdirs(dir, NULL) == 0);
    /* A dead pid: a child that has exited and been reaped. */
    pid_t child = fork();
    if (child == 0) _exit(0);
    waitpid(child, NULL, 0);
    long dead = (long)child, live = (long)getppid();
    char p[2048];
    snprintf(p, sizeof p, "%s/00000000000000aa_0.json.tmp.%ld", dir, dead);
    CHECK(cu_write_file_atomic(p, "{}", 2, NULL) == 0);
    snprintf(p, sizeof p, "%s/00000000000000aa_0.%ld-3", dir, dead);
    CHECK(cu_mkdirs(p, NULL) == 0);
    snprintf(p, sizeof p, "%s/00000000000000aa_0.%ld-3/view_0.png", dir, dead);
    CHECK(cu_write_file_atomic(p, "x", 1, NULL) == 0);
    snprintf(p, sizeof p, "%s/00000000000000bb_0.json.tmp.%ld", dir, live);
    CHECK(cu_write_file_atomic(p, "{}", 2, NULL) == 0);
    snprintf(p, sizeof p, "%s/unrelated.txt", dir);
    CHECK(cu_write_file_atomic(p, "keep", 4, NULL) == 0);
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    CHECK_EQ_INT(cu_disk_cache_query_stats(dc).stale_removed, 2);
    CHECK_EQ_INT(cu_disk_cache_query_stats(dc).entries, 0);
    CHECK_EQ_INT(count_dir_entries(dir, NULL), 2); /* the live writer's temporary and unrelated.txt */
    CHECK_EQ_INT(cu_disk_cache_get(dc, 0xaa, 0, &(cu_cache_entry){0}), CU_CACHE_MISS);
    cu_disk_cache_close(dc);
}

/* The n-th I/O step of a put fails, for every n until a put gets through. */
static int fault_sweep(const char *dir, int nfiles, bool with_old, int *points) {
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    if (!dc) return -1;
    const uint64_t h = 0x5555aaaa5555aaaaull;
    int cur = -1, failures = 0;
    if (with_old) {
        CHECK_EQ_INT(put_version(dc, h, 0, 100, nfiles, &err), 0);
        cur = 100;
    }
    int n;
    for (n = 1; n < 1000; n++) {
        int v = 200 + n;
        cu_fault_io_countdown = n;
        cu_error_clear(&err);
        cu_test_capture_begin();
        cu_status st = put_version(dc, h, 0, v, nfiles, &err);
        cu_test_capture_end();
        int left = cu_fault_io_countdown;
        cu_fault_io_countdown = 0;
        int cands[2] = {cur, v};
        int held = held_version(dc, h, 0, nfiles, cands, 2);
        if (st == 0) {
            CHECK_MSG(held == v, "n=%d: put succeeded but holds %d", n, held);
            cur = v;
        } else {
            failures++;
            CHECK_MSG(st == CU_EXIT_IO, "n=%d: status %d", n, st);
            CHECK_MSG(err.msg[0] != 0, "n=%d: no message", n);
            /* the message says why (the injected errno) and names a file of the cache folder */
            CHECK_MSG(strstr(err.msg, strerror(cu_fault_io_errno)) != NULL, "n=%d: %s", n, err.msg);
            CHECK_MSG(strstr(err.msg, dir) != NULL, "n=%d: message names no file: %s", n, err.msg);
            CHECK_MSG(strstr(cu_test_capture_text(), "failed") != NULL, "n=%d: not logged", n);
            CHECK_MSG(held == cur, "n=%d: after a failed put holds %d, want the old %d", n, held, cur);
            /* Nothing half-written is left behind: one record + one data folder, or nothing. */
            int entries = count_dir_entries(dir, NULL);
            CHECK_MSG(entries == (cur >= 0 ? 2 : 0), "n=%d: %d names in the folder", n, entries);
        }
        if (left > 0) break; /* the fault point was past the end of the put */
    }
    *points = n - 1;
    cu_disk_cache_close(dc);
    return failures;
}

TEST(cache, fault_injection_every_step) {
    /* A put of k files has 3k + 5 fault points: mkdir, k × (write, fsync, rename), the folder's
     * fsync, and the record's write, fsync, rename. Each is failed in turn, over an existing
     * version and into an empty cache. */
    char dir[1024];
    int total = 0;
    static const int errnos[] = {EIO, ENOSPC}; /* a failing disk, a full disk */
    for (int e = 0; e < 2; e++) {
        cu_fault_io_errno = errnos[e];
        for (int with_old = 1; with_old >= 0; with_old--) {
            for (int k = 1; k <= 6; k += (k == 1 ? 2 : 3)) { /* 1, 3, 6 files */
                char name[32];
                snprintf(name, sizeof name, "fault_%d_%d_%d", e, with_old, k);
                cu_test_scratch(dir, sizeof dir, name);
                int points = 0;
                int failures = fault_sweep(dir, k, with_old != 0, &points);
                CHECK_EQ_INT(points, 3 * k + 5);
                CHECK_EQ_INT(failures, 3 * k + 5);
                total += points;
            }
        }
    }
    cu_fault_io_errno = 0;
    printf("cache_fault_injection: %d fault points tried (1, 3 and 6 files, with and without an old version, "
           "EIO and ENOSPC), every one left the old version or the new one and reported status 3\n",
           total);
    CHECK_EQ_INT(total, 180);
}

TEST(cache, events_are_json_lines) {
    char line[2048];
    cu_event_field f[] = {CU_EVF_HASH("hash", 0xabcull), CU_EVF_INT("level", 1), CU_EVF_STR("why", "a \"q\"\n"),
                          CU_EVF_NUM("ms", 1.5), CU_EVF_BOOL("ok", 1)};
    int n = cu_event_format_json(line, sizeof line, CU_EV_CACHE_HIT, 0.25, f, 5);
    CHECK(n > 0 && strchr(line, '\n') == NULL);
    cJSON *o = cJSON_Parse(line);
    CHECK(o != NULL);
    if (o) {
        CHECK_STR(cJSON_GetObjectItem(o, "event")->valuestring, "cache-hit");
        CHECK_STR(cJSON_GetObjectItem(o, "hash")->valuestring, "0000000000000abc");
        CHECK_EQ_INT(cJSON_GetObjectItem(o, "level")->valueint, 1);
        CHECK_STR(cJSON_GetObjectItem(o, "why")->valuestring, "a \"q\"\n");
        CHECK_NEAR(cJSON_GetObjectItem(o, "ms")->valuedouble, 1.5, 0);
        CHECK(cJSON_IsTrue(cJSON_GetObjectItem(o, "ok")));
        cJSON_Delete(o);
    }
    /* A tiny buffer still gives a closed object. */
    char small[16];
    cu_event_format_json(small, sizeof small, "reload", 0, f, 5);
    CHECK(small[strlen(small) - 1] == '}');
    /* Through the log in JSON mode: the cache's own events. */
    char dir[1024];
    cu_test_scratch(dir, sizeof dir, "events");
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir}, &err);
    cu_log_set_json(true);
    cu_test_capture_begin();
    cu_disk_cache_get(dc, 7, 0, &(cu_cache_entry){0});
    put_version(dc, 7, 0, 1, 1, &err);
    cu_cache_entry e;
    cu_disk_cache_get(dc, 7, 0, &e);
    cu_cache_entry_free(&e);
    CU_EVENT(CU_EV_RELOAD, CU_EVF_STR("path", "scene.json"));
    cu_test_capture_end();
    cu_log_set_json(false);
    const char *t = cu_test_capture_text();
    CHECK_MSG(strstr(t, "EVENT: {\"event\":\"cache-miss\"") != NULL, "%s", t);
    CHECK_MSG(strstr(t, "EVENT: {\"event\":\"cache-put\"") != NULL, "%s", t);
    CHECK_MSG(strstr(t, "EVENT: {\"event\":\"cache-hit\"") != NULL, "%s", t);
    CHECK_MSG(strstr(t, "\"hash\":\"0000000000000007\"") != NULL, "%s", t);
    CHECK_MSG(strstr(t, "EVENT: {\"event\":\"reload\"") != NULL, "%s", t);
    cu_disk_cache_close(dc);
}

TEST(cache, paper_sized_entry_timing) {
    /* A paper-sized cloud: 32 ring views + under + sun map, 256² PNGs of ~150 kB (random bytes,
     * as incompressible as PNG data). Prints put and verified-get times. */
    char dir[1024];
    cu_test_scratch(dir, sizeof dir, "paper");
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    enum { N = 34, SZ = 150000 };
    unsigned char *buf = malloc((size_t)N * SZ);
    uint32_t s = 99;
    for (size_t i = 0; i < (size_t)N * SZ; i++) {
        s = s * 1664525u + 1013904223u;
        buf[i] = (unsigned char)(s >> 24);
    }
    cu_cache_file files[N];
    char names[N][16];
    for (int k = 0; k < N; k++) {
        snprintf(names[k], sizeof names[k], "view_%d.png", k);
        files[k] = (cu_cache_file){.name = names[k], .data = buf + (size_t)k * SZ, .size = SZ};
    }
    double t0 = cu_wall_seconds();
    CHECK_EQ_INT(cu_disk_cache_put(dc, 0xabc, 0, files, N, &err), 0);
    double t1 = cu_wall_seconds();
    cu_cache_entry e;
    CHECK_EQ_INT(cu_disk_cache_get(dc, 0xabc, 0, &e), CU_CACHE_HIT);
    double t2 = cu_wall_seconds();
    CHECK_EQ_INT(e.file_count, N);
    cu_cache_entry_free(&e);
    printf("cache_paper_entry: %d files, %.1f MB: put %.1f ms, verified get %.1f ms\n", N, N * SZ / 1e6,
           (t1 - t0) * 1e3, (t2 - t1) * 1e3);
    free(buf);
    cu_disk_cache_close(dc);
}

TEST(cache, adopt_an_edited_file) {
    /* "An edited PNG in the cache is picked up": a deliberate edit is adopted (new record), after
     * which get verifies the edited bytes; damage that is not adopted stays a corrupt miss. */
    char dir[1024];
    cu_test_scratch(dir, sizeof dir, "adopt");
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    CHECK_EQ_INT(put_version(dc, 11, 0, 1, 2, &err), 0);
    char p[2048];
    data_file_path(dc, 11, 0, "view_1.png", p, sizeof p);
    CHECK_EQ_INT(cu_write_file_atomic(p, "edited by hand", 14, &err), 0);
    CHECK_EQ_INT(cu_disk_cache_adopt(dc, 11, 0, &err), 0);
    cu_cache_entry e;
    CHECK_EQ_INT(cu_disk_cache_get(dc, 11, 0, &e), CU_CACHE_HIT);
    void *bytes = NULL;
    size_t n = 0;
    CHECK_EQ_INT(cu_cache_entry_read(&e, "view_1.png", &bytes, &n, &err), 0);
    CHECK(n == 14 && bytes && memcmp(bytes, "edited by hand", 14) == 0);
    free(bytes);
    cu_cache_entry_free(&e);
    CHECK_EQ_INT(cu_disk_cache_adopt(dc, 12, 0, &err), 2); /* no such entry */
    CHECK_EQ_INT(cu_disk_cache_query_stats(dc).corrupt, 0);
    cu_disk_cache_close(dc);
}
