/* test_cache_crash.c — kill -9 at random moments while a process writes the disk cache (docs/reliability.md).
 *
 * 50 times: start tests/crash/cache_writer (fork + exec), wait for it to open the cache, let it run 1–40 ms (puts, replacements,
 * GC, removals), SIGKILL it, then open the cache as the next run would. Every record present must
 * verify (no corrupt entry), every entry's files must come from one put (their self-describing
 * headers agree), stale temporaries must be cleaned, and nothing left in the folder may be other
 * than a record or the data folder a record names. The seed is printed; CU_CRASH_SEED repeats it. */
#include "tests/test.h"

#include <dirent.h>
#include <inttypes.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "assets/disk_cache.h"
#include "core/util.h"
#include "tests/crash/cache_writer.h"

/* Verify every entry of the folder; returns the number verified, -1 on a failure (reported). */
static int verify_all(const char *dir, int run) {
    cu_error err;
    cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true}, &err);
    if (!dc) {
        CHECK_MSG(false, "run %d: open: %s", run, err.msg);
        return -1;
    }
    int verified = 0;
    bool ok = true;
    for (int hi = 0; hi < CW_HASHES; hi++) {
        uint64_t hash = (uint64_t)CW_HASH_BASE + (uint64_t)hi;
        for (int level = 0; level < 2; level++) {
            if (!(cu_disk_cache_levels(dc, hash) & (1u << level))) continue;
            cu_cache_entry e;
            cu_cache_result r = cu_disk_cache_get(dc, hash, level, &e);
            if (r != CU_CACHE_HIT) {
                CHECK_MSG(false, "run %d: entry %016" PRIx64 "_%d present but %s", run, hash, level,
                          r == CU_CACHE_CORRUPT ? "corrupt" : "missing");
                ok = false;
                continue;
            }
            uint32_t seq0 = 0;
            for (int k = 0; k < e.file_count; k++) {
                char p[2048];
                cu_cache_entry_path(&e, e.files[k].name, p, sizeof p);
                size_t n = 0;
                char *data = cu_read_file(p, &n, 1 << 20, NULL);
                uint32_t seq = 0;
                int nfiles;
                char want[32];
                snprintf(want, sizeof want, "view_%d.png", k);
                bool good = data && strcmp(e.files[k].name, want) == 0 &&
                            cw_check_file((unsigned char *)data, n, hash, level, k, &seq, &nfiles) &&
                            nfiles == e.file_count && (k == 0 || seq == seq0);
                if (k == 0) seq0 = seq;
                free(data);
                if (!good) {
                    CHECK_MSG(false, "run %d: entry %016" PRIx64 "_%d file %d is not from one put", run, hash, level, k);
                    ok = false;
                }
            }
            cu_cache_entry_free(&e);
            verified++;
        }
    }
    CHECK_MSG(cu_disk_cache_query_stats(dc).corrupt == 0, "run %d: corrupt entries", run);
    cu_disk_cache_close(dc);
    /* Nothing but records and the data folders they name. */
    DIR *dh = opendir(dir);
    struct dirent *de;
    int records = 0, folders = 0, other = 0;
    while (dh && (de = readdir(dh))) {
        const char *nm = de->d_name;
        if (!strcmp(nm, ".") || !strcmp(nm, "..")) continue;
        size_t l = strlen(nm);
        if (l == 23 && !strcmp(nm + 18, ".json")) records++;
        else if (l > 19 && nm[18] == '.' && !strstr(nm, ".tmp.")) folders++;
        else {
            other++;
            CHECK_MSG(false, "run %d: left in the folder: %s", run, nm);
        }
    }
    if (dh) closedir(dh);
    CHECK_MSG(records == folders && records == verified, "run %d: %d records, %d folders, %d verified", run, records,
              folders, verified);
    return ok && other == 0 ? verified : -1;
}

TEST(cache_crash, kill9_50_times) {
    char exe[2048], dir[1024];
    cu_test_helper_path("CU_CACHE_WRITER", "cu_cache_writer", exe, sizeof exe);
    CHECK_MSG(access(exe, X_OK) == 0, "no writer at %s", exe);
    if (access(exe, X_OK) != 0) return;
    snprintf(dir, sizeof dir, "%s/crash", cu_test_tmpdir());
    CHECK(cu_mkdirs(dir, NULL) == 0);
    const char *se = getenv("CU_CRASH_SEED");
    unsigned seed = se ? (unsigned)strtoul(se, NULL, 10) : (unsigned)time(NULL);
    srand(seed);
    cu_log_set_level(CU_LOG_WARN);
    int survived = 0, total_verified = 0, killed = 0;
    uint64_t stale = 0;
    for (int run = 0; run < 50; run++) {
        int fds[2];
        CHECK(pipe(fds) == 0);
        pid_t pid = fork();
        if (pid == 0) {
            char s[32];
            snprintf(s, sizeof s, "%d", run + 1);
            dup2(fds[1], 1);
            close(fds[0]);
            close(fds[1]);
            execl(exe, exe, dir, s, (char *)NULL);
            _exit(127);
        }
        CHECK(pid > 0);
        if (pid <= 0) return;
        close(fds[1]);
        char ready = 0;
        CHECK(read(fds[0], &ready, 1) == 1 && ready == 'R');
        close(fds[0]);
        cu_test_sleep_ms(1 + rand() % 40 + (run == 0 ? 30 : 0));
        kill(pid, SIGKILL);
        int status = 0;
        waitpid(pid, &status, 0);
        if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) killed++;
        else CHECK_MSG(false, "run %d: writer exited with status %d before the kill", run, status);
        /* Count what the next open cleans. */
        cu_disk_cache *peek = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = dir, .quiet = true, .no_clean = true}, NULL);
        if (peek) {
            stale += (uint64_t)cu_disk_cache_clean(peek);
            cu_disk_cache_close(peek);
        }
        int v = verify_all(dir, run);
        if (v >= 0) {
            survived++;
            total_verified += v;
        }
    }
    printf("cache_crash: seed %u: %d/50 kill -9 runs survived (%d killed mid-run), %d entries verified, "
           "%llu stale temporaries cleaned\n",
           seed, survived, killed, total_verified, (unsigned long long)stale);
    CHECK_EQ_INT(survived, 50);
    CHECK_EQ_INT(killed, 50);
    CHECK_MSG(total_verified > 0, "the writer never committed an entry: the test proves nothing");
    CHECK_MSG(stale > 0, "no kill landed inside a put: the test proves little");
}
