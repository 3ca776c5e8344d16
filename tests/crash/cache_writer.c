/* cache_writer.c — the victim of the kill -9 test (tests/unit/test_cache_crash.c).
 *
 * Usage: cu_cache_writer DIR SEED   (writes one byte "R" to stdout once the cache is open)
 * Writes disk-cache entries in an endless loop — 6 hashes × 2 levels, 1..6 files of 1 B..48 kB,
 * replacing entries, running GC under a small budget and removing entries now and then — until
 * it is killed. Every file starts with a header line naming (hash, level, seq, file, nfiles) and
 * its body is a function of those, so the test can tell a complete entry of one put from a mix
 * of two without trusting the cache's own checksums. */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "assets/disk_cache.h"
#include "tests/crash/cache_writer.h"

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: cu_cache_writer DIR SEED\n");
        return 2;
    }
    cu_log_set_level(CU_LOG_ERROR);
    uint32_t rng = (uint32_t)strtoul(argv[2], NULL, 10) * 2654435761u + 1;
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = argv[1], .max_bytes = 600000, .quiet = true},
                                           &err);
    if (!dc) {
        fprintf(stderr, "%s\n", err.msg);
        return 3;
    }
    /* Tell the test we are up (sanitizer start-up can take longer than the kill delay). */
    if (write(1, "R", 1) != 1) return 3;
    static unsigned char bufs[CW_MAX_FILES][CW_MAX_SIZE + 256];
    char names[CW_MAX_FILES][32];
    for (uint32_t i = 0;; i++) {
        rng = rng * 1664525u + 1013904223u;
        uint64_t hash = CW_HASH_BASE + (rng >> 8) % CW_HASHES;
        int level = (int)((rng >> 4) & 1);
        rng = rng * 1664525u + 1013904223u;
        if ((rng >> 24) < 8) {
            cu_disk_cache_remove(dc, hash, level);
            continue;
        }
        int nfiles = 1 + (int)((rng >> 8) % CW_MAX_FILES);
        uint32_t seq = (uint32_t)strtoul(argv[2], NULL, 10) * 100000u + i;
        cu_cache_file files[CW_MAX_FILES];
        for (int k = 0; k < nfiles; k++) {
            rng = rng * 1664525u + 1013904223u;
            size_t body = (rng >> 8) % CW_MAX_SIZE;
            size_t n = cw_make_file(bufs[k], sizeof bufs[k], hash, level, seq, k, nfiles, body);
            snprintf(names[k], sizeof names[k], "view_%d.png", k);
            files[k] = (cu_cache_file){.name = names[k], .data = bufs[k], .size = n};
        }
        if (cu_disk_cache_put(dc, hash, level, files, nfiles, &err)) fprintf(stderr, "put: %s\n", err.msg);
    }
}
