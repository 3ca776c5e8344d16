/* test_save_crash.c — a scene save never leaves a mix of two versions (docs/reliability.md).
 *
 * save_faults: the n-th write, fsync or rename of cu_scene_save_file (what the editor's Ctrl+S
 * and `cumulus scene --out` call) fails with EIO, then with ENOSPC, for every n until a save gets
 * through, over an existing file and into an empty folder. After each failure: status 3, a
 * message naming the file and the error, the file byte for byte the old version (or still
 * absent), no temporary left; then the next save succeeds (the program keeps running).
 *
 * save_crash: 50 times, start tests/crash/scene_writer (fork + exec; it saves versions of a scene
 * through the editor's save in a loop and reports each completed save), SIGKILL it at a random
 * moment, and check: the file parses, it is byte for byte one complete version, that version is
 * the last one reported saved or the one after it (nothing saved is lost), and no temporary
 * accumulates (the next save removes what a killed one left). The seed is printed;
 * CU_CRASH_SEED repeats it. */
#include "tests/test.h"

#include <dirent.h>
#include <errno.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "core/util.h"
#include "scene/scene.h"
#include "tests/crash/scene_writer.h"

static void fresh_dir(char *dst, size_t cap, const char *name) {
    cu_test_scratch(dst, cap, name);
    CHECK(cu_mkdirs(dst, NULL) == 0);
}

/* Names in dir other than `keep`; the first such name into first[cap]. */
static int other_names(const char *dir, const char *keep, char *first, size_t cap) {
    DIR *d = opendir(dir);
    int n = 0;
    struct dirent *de;
    if (first && cap) first[0] = 0;
    while (d && (de = readdir(d))) {
        if (!strcmp(de->d_name, ".") || !strcmp(de->d_name, "..") || !strcmp(de->d_name, keep)) continue;
        if (n++ == 0 && first) snprintf(first, cap, "%s", de->d_name);
    }
    if (d) closedir(d);
    return n;
}

/* The file is exactly `want` (NULL: the file does not exist). */
static bool file_is(const char *path, const char *want) {
    size_t n = 0;
    char *t = cu_read_file(path, &n, 0, NULL);
    bool ok = want ? t && n == strlen(want) && memcmp(t, want, n) == 0 : !t && !cu_file_exists(path);
    free(t);
    return ok;
}

static cu_status save_version(const char *path, long v, cu_error *err) {
    cu_scene s;
    cu_status st = cu_scene_load_default(&s, err);
    if (st) return st;
    sw_apply(&s, v);
    st = cu_scene_save_file(&s, path, err);
    cu_scene_free(&s);
    return st;
}

/* Fail step n = 1, 2, ... of a save until one gets through; returns the fault points tried. */
static int sweep(const char *dir, int errnum, bool with_old) {
    char path[1200];
    snprintf(path, sizeof path, "%s/scene.json", dir);
    char *old = NULL;
    cu_error err = {0};
    if (with_old) {
        CHECK_EQ_INT(save_version(path, 1, &err), 0);
        old = sw_text(1);
    }
    int n;
    for (n = 1; n < 100; n++) {
        long v = 100 + n;
        cu_fault_io_errno = errnum;
        cu_fault_io_countdown = n;
        cu_error_clear(&err);
        cu_status st = save_version(path, v, &err);
        int left = cu_fault_io_countdown;
        cu_fault_io_countdown = 0;
        cu_fault_io_errno = 0;
        char *now = sw_text(v), extra[256];
        if (st == 0) {
            CHECK_MSG(file_is(path, now), "n=%d: the save succeeded but the file is not the new version", n);
        } else {
            CHECK_MSG(st == CU_EXIT_IO, "n=%d: status %d", n, st);
            CHECK_MSG(strstr(err.msg, path) != NULL, "n=%d: the message names no file: %s", n, err.msg);
            CHECK_MSG(strstr(err.msg, strerror(errnum)) != NULL, "n=%d: the message lacks the error: %s", n, err.msg);
            CHECK_MSG(file_is(path, old), "n=%d (%s): after a failed save the file is not the old version", n,
                      strerror(errnum));
            CHECK_MSG(other_names(dir, "scene.json", extra, sizeof extra) == 0, "n=%d: left in the folder: %s", n,
                      extra);
            /* The program goes on: the next save works, then the old version is put back. */
            CHECK_MSG(save_version(path, v, &err) == 0, "n=%d: the save after a failure: %s", n, err.msg);
            CHECK(file_is(path, now));
            if (with_old) CHECK_EQ_INT(save_version(path, 1, &err), 0);
            else unlink(path);
        }
        free(now);
        if (left > 0) break; /* the fault point was past the end of the save */
    }
    free(old);
    return n - 1;
}

TEST(save_faults, every_step_fails_with_eio_and_enospc) {
    static const int errnos[] = {EIO, ENOSPC};
    int total = 0;
    char dir[1024];
    for (int e = 0; e < 2; e++)
        for (int with_old = 1; with_old >= 0; with_old--) {
            char name[64];
            snprintf(name, sizeof name, "save_fault_%d_%d", e, with_old);
            fresh_dir(dir, sizeof dir, name);
            int points = sweep(dir, errnos[e], with_old != 0);
            /* write, fsync, rename (the scene is written with one write call) */
            CHECK_EQ_INT(points, 3);
            total += points;
        }
    printf("save_faults: %d fault points tried (write, fsync, rename; over an old file and into an empty folder; "
           "EIO and ENOSPC): every failed save left the old file byte for byte, no temporary, and the next save "
           "succeeded\n",
           total);
    CHECK_EQ_INT(total, 12);
}

/* ---- kill -9 --------------------------------------------------------------------------------- */

TEST(save_crash, kill9_during_save_50_times) {
    char exe[2048], dir[1024], path[1200];
    cu_test_helper_path("CU_SCENE_WRITER", "cu_scene_writer", exe, sizeof exe);
    CHECK_MSG(access(exe, X_OK) == 0, "no writer at %s", exe);
    if (access(exe, X_OK) != 0) return;
    fresh_dir(dir, sizeof dir, "save_crash");
    snprintf(path, sizeof path, "%s/scene.json", dir);
    const char *se = getenv("CU_CRASH_SEED");
    unsigned seed = se ? (unsigned)strtoul(se, NULL, 10) : (unsigned)time(NULL);
    srand(seed);
    int survived = 0, killed = 0, left_temp = 0;
    long saves = 0;
    for (int run = 0; run < 50; run++) {
        int fds[2];
        CHECK(pipe(fds) == 0);
        long first = (long)run * 10000;
        pid_t pid = fork();
        if (pid == 0) {
            char s[32];
            snprintf(s, sizeof s, "%ld", first);
            dup2(fds[1], 1);
            close(fds[0]);
            close(fds[1]);
            execl(exe, exe, path, s, (char *)NULL);
            _exit(127);
        }
        CHECK(pid > 0);
        if (pid <= 0) return;
        close(fds[1]);
        long v0 = -1;
        CHECK_MSG(read(fds[0], &v0, sizeof v0) == (ssize_t)sizeof v0 && v0 == first, "run %d: the writer did not start",
                  run);
        cu_test_sleep_ms(1 + rand() % 40);
        kill(pid, SIGKILL);
        int status = 0;
        waitpid(pid, &status, 0);
        if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) killed++;
        else CHECK_MSG(false, "run %d: the writer exited with status %d before the kill", run, status);
        /* The last version the writer saw saved: the file may hold it or the one after it. */
        long last = v0, x;
        while (read(fds[0], &x, sizeof x) == (ssize_t)sizeof x) last = x;
        close(fds[0]);
        saves += last - first + 1;
        bool ok = true;
        cu_scene s;
        cu_error err = {0};
        if (cu_scene_load_file(&s, path, &err)) {
            CHECK_MSG(false, "run %d: the saved scene does not load: %s", run, err.msg);
            ok = false;
        } else {
            long v = sw_version_of(&s);
            cu_scene_free(&s);
            char *want = v >= 0 ? sw_text(v) : NULL;
            if (!want || !file_is(path, want)) {
                CHECK_MSG(false, "run %d: the file is not a complete version (version %ld)", run, v);
                ok = false;
            } else if (v != last && v != last + 1) {
                CHECK_MSG(false, "run %d: the file holds version %ld, but %ld was saved", run, v, last);
                ok = false;
            }
            free(want);
        }
        /* At most the killed writer's temporary; an earlier one was removed by the next save. */
        char tmpname[64], extra[256];
        snprintf(tmpname, sizeof tmpname, "scene.json.tmp.%ld", (long)pid);
        int others = other_names(dir, "scene.json", extra, sizeof extra);
        if (others == 1 && !strcmp(extra, tmpname)) left_temp++;
        else if (others != 0) {
            CHECK_MSG(false, "run %d: %d names besides the scene, e.g. %s", run, others, extra);
            ok = false;
        }
        if (ok) survived++;
    }
    /* The stale temporary of the last run goes with the next save. */
    int stale = other_names(dir, "scene.json", NULL, 0);
    CHECK_EQ_INT(cu_remove_stale_temps(path), stale);
    CHECK_EQ_INT(other_names(dir, "scene.json", NULL, 0), 0);
    printf("save_crash: seed %u: %d/50 kill -9 runs survived (%d killed), %ld saves completed, %d kills left a "
           "temporary (removed by the next save)\n",
           seed, survived, killed, saves, left_temp);
    CHECK_EQ_INT(survived, 50);
    CHECK_EQ_INT(killed, 50);
    CHECK_MSG(left_temp > 0, "no kill landed inside a save: the test proves little");
}
