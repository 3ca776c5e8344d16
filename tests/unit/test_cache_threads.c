/* test_cache_threads.c — one disk cache used from several threads at once (run under TSan):
 * puts replacing the same entries, gets verifying them, GC under a small budget, and a second
 * cache object of the same process on the same folder. Every hit must
 * hold the files of one put; no entry may ever be judged corrupt. */
#include "tests/test.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "assets/disk_cache.h"
#include "core/util.h"
#include "tests/crash/cache_writer.h"

typedef struct targ {
    cu_disk_cache *dc;
    int id;
    int hits, bad, put_errors;
} targ;

static void *worker(void *p) {
    targ *a = p;
    static __thread unsigned char bufs[3][8192];
    uint32_t rng = (uint32_t)a->id * 2654435761u + 7;
    for (int i = 0; i < 40; i++) {
        rng = rng * 1664525u + 1013904223u;
        uint64_t hash = CW_HASH_BASE + (rng >> 8) % 4;
        int level = (int)((rng >> 4) & 1);
        if ((rng >> 20) % 2 == 0) {
            int nfiles = 1 + (int)((rng >> 12) % 3);
            uint32_t seq = (uint32_t)a->id * 1000u + (uint32_t)i;
            cu_cache_file f[3];
            char names[3][16];
            for (int k = 0; k < nfiles; k++) {
                snprintf(names[k], sizeof names[k], "view_%d.png", k);
                size_t n = cw_make_file(bufs[k], sizeof bufs[k], hash, level, seq, k, nfiles, 100 + (size_t)(rng % 4000));
                f[k] = (cu_cache_file){.name = names[k], .data = bufs[k], .size = n};
            }
            cu_error err;
            if (cu_disk_cache_put(a->dc, hash, level, f, nfiles, &err)) a->put_errors++;
        } else {
            cu_cache_entry e;
            if (cu_disk_cache_get(a->dc, hash, level, &e) != CU_CACHE_HIT) continue;
            a->hits++;
            /* The files may be replaced after get returns (documented); read what is there. */
            uint32_t seq0 = 0;
            for (int k = 0; k < e.file_count; k++) {
                char path[2048];
                cu_cache_entry_path(&e, e.files[k].name, path, sizeof path);
                size_t n = 0;
                char *d = cu_read_file(path, &n, 1 << 20, NULL);
                uint32_t seq = 0;
                int nf = 0;
                if (!d) break; /* replaced meanwhile: its folder is being removed file by file */
                if (!cw_check_file((unsigned char *)d, n, hash, level, k, &seq, &nf) || nf != e.file_count ||
                    (k > 0 && seq != seq0))
                    a->bad++;
                if (k == 0) seq0 = seq;
                free(d);
            }
            cu_cache_entry_free(&e);
        }
    }
    return NULL;
}

TEST(cache_threads, puts_and_gets) {
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/threads", cu_test_tmpdir());
    cu_error err;
    cu_log_set_level(CU_LOG_ERROR);
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .max_bytes = 40000, .quiet = true}, &err);
    /* A second object on the same folder in the same process (say the bake and the runtime). */
    cu_disk_cache *dc2 = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .max_bytes = 40000, .quiet = true}, &err);
    CHECK(dc != NULL && dc2 != NULL);
    if (!dc || !dc2) return;
    pthread_t t[4];
    targ a[4];
    for (int i = 0; i < 4; i++) {
        a[i] = (targ){.dc = i < 2 ? dc : dc2, .id = i + 1};
        pthread_create(&t[i], NULL, worker, &a[i]);
    }
    int hits = 0, bad = 0, perr = 0;
    for (int i = 0; i < 4; i++) {
        pthread_join(t[i], NULL);
        hits += a[i].hits;
        bad += a[i].bad;
        perr += a[i].put_errors;
    }
    cu_disk_cache_stats s = cu_disk_cache_query_stats(dc), s2 = cu_disk_cache_query_stats(dc2);
    CHECK_EQ_INT(bad, 0);
    CHECK_EQ_INT(perr, 0);
    CHECK_EQ_INT(s.corrupt + s2.corrupt, 0);
    CHECK(s.puts > 0 && s2.puts > 0 && hits > 0);
    CHECK_EQ_INT(cu_disk_cache_clean(dc), 0); /* nothing stale once every put is done */
    cu_disk_cache_close(dc);
    cu_disk_cache_close(dc2);
    cu_log_set_level(CU_LOG_INFO);
}
