/* test_watch.c — the hot-reload watcher (engine/assets/watch.h), every case in both modes:
 * inotify and the mtime+size polling fallback. A change is detected and reported once, a burst
 * is coalesced, a file that is still being written is RETRY (never CHANGED while it grows), a
 * consumer's parse failure is re-reported after retry_ms, a missing file is RETRY and the last
 * good version stays, folders see entries come and go. */
#include "tests/test.h"

#include <fcntl.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "assets/watch.h"
#include "core/util.h"

typedef struct seen {
    int changed, retry, changed_retry;
    uint32_t last_version;
} seen;

/* Poll every 5 ms for up to timeout_ms or until a CHANGED arrives (when stop_on_change). */
static seen poll_for(cu_watch *w, cu_watch_item it, int timeout_ms, bool stop_on_change) {
    seen s = {0};
    for (int t = 0; t <= timeout_ms; t += 5) {
        cu_watch_event ev[8];
        int n = cu_watch_poll(w, ev, 8);
        for (int i = 0; i < n; i++) {
            if (ev[i].item.id != it.id) continue;
            if (ev[i].kind == CU_WATCH_CHANGED) {
                s.changed++;
                if (ev[i].is_retry) s.changed_retry++;
            } else {
                s.retry++;
            }
            s.last_version = ev[i].version;
        }
        if (stop_on_change && s.changed) break;
        cu_test_sleep_ms(5);
    }
    return s;
}

static cu_watch *make(bool polling) {
    cu_error err;
    cu_watch *w = cu_watch_make(&(cu_watch_desc){.polling = polling, .settle_ms = 10, .retry_ms = 30, .max_retries = 2},
                                &err);
    CHECK(w != NULL);
    if (w) CHECK(cu_watch_uses_inotify(w) == !polling);
    return w;
}

static void path_in(char *dst, size_t cap, const char *mode, const char *name) {
    snprintf(dst, cap, "%s/watch_%s", cu_test_tmpdir(), mode);
    cu_mkdirs(dst, NULL);
    size_t l = strlen(dst);
    snprintf(dst + l, cap - l, "/%s", name);
}

static void write_text(const char *path, const char *text) {
    CHECK(cu_write_file_atomic(path, text, strlen(text), NULL) == 0);
}

static void case_change_once(bool polling) {
    const char *mode = polling ? "poll" : "inotify";
    char p[1024];
    path_in(p, sizeof p, mode, "scene.json");
    write_text(p, "{\"version\": 1}");
    cu_watch *w = make(polling);
    cu_error err;
    cu_watch_item it = cu_watch_add(w, p, NULL, &err);
    CHECK(it.id != 0);
    CHECK_EQ_INT(cu_watch_polled_count(w), polling ? 1 : 0);
    seen s = poll_for(w, it, 40, false);
    CHECK_EQ_INT(s.changed + s.retry, 0); /* nothing happened */
    write_text(p, "{\"version\": 2, \"x\": 1}");
    s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    CHECK_EQ_INT(s.retry, 0);
    CHECK_EQ_INT(cu_watch_version(w, it), 1);
    s = poll_for(w, it, 60, false);
    CHECK_EQ_INT(s.changed + s.retry, 0); /* reported once */
    /* A burst of rewrites between two looks is one change. */
    for (int i = 0; i < 20; i++) {
        char text[64];
        snprintf(text, sizeof text, "{\"version\": %d%*s}", 3 + i, i, "");
        write_text(p, text);
    }
    s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    s = poll_for(w, it, 60, false);
    CHECK_EQ_INT(s.changed, 0);
    CHECK_EQ_INT(cu_watch_version(w, it), 2);
    cu_watch_remove(w, it);
    CHECK_EQ_INT(cu_watch_version(w, it), 0); /* stale handle */
    cu_watch_destroy(w);
}

TEST(watch, change_reported_once_inotify) { case_change_once(false); }
TEST(watch, change_reported_once_polling) { case_change_once(true); }

static void case_being_written(bool polling) {
    const char *mode = polling ? "poll" : "inotify";
    char p[1024];
    path_in(p, sizeof p, mode, "cloud.json");
    unlink(p);
    write_text(p, "old");
    cu_watch *w = make(polling);
    cu_error err;
    cu_watch_item it = cu_watch_add(w, p, NULL, &err);
    /* A writer that keeps the file open and appends between our looks. */
    int fd = open(p, O_WRONLY | O_TRUNC);
    CHECK(fd >= 0);
    int changed = 0, retry = 0;
    for (int i = 0; i < 12; i++) {
        CHECK(write(fd, "0123456789", 10) == 10);
        cu_watch_event ev[4];
        int n = cu_watch_poll(w, ev, 4);
        for (int k = 0; k < n; k++) {
            if (ev[k].kind == CU_WATCH_CHANGED) changed++;
            else retry++;
        }
        cu_test_sleep_ms(2);
    }
    CHECK_EQ_INT(changed, 0); /* never reported while growing */
    CHECK_MSG(retry >= 10, "retry reported %d times", retry);
    close(fd);
    seen s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    CHECK_EQ_INT(cu_watch_version(w, it), 1);
    cu_watch_destroy(w);
}

TEST(watch, being_written_is_retry_inotify) { case_being_written(false); }
TEST(watch, being_written_is_retry_polling) { case_being_written(true); }

static void case_consumer_retry(bool polling) {
    const char *mode = polling ? "poll" : "inotify";
    char p[1024];
    path_in(p, sizeof p, mode, "bad.json");
    write_text(p, "{}");
    cu_watch *w = make(polling);
    cu_error err;
    cu_watch_item it = cu_watch_add(w, p, NULL, &err);
    write_text(p, "{\"malformed\": ");
    seen s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    /* The consumer cannot parse it: keep the last good state, ask again. */
    cu_watch_retry(w, it);
    s = poll_for(w, it, 1000, true);
    CHECK_EQ_INT(s.changed, 1);
    CHECK_EQ_INT(s.changed_retry, 1);
    CHECK_EQ_INT(s.last_version, 1); /* same content: same version */
    cu_watch_retry(w, it);
    s = poll_for(w, it, 1000, true);
    CHECK_EQ_INT(s.changed_retry, 1);
    /* max_retries = 2: a third failure waits for a real change. */
    cu_watch_retry(w, it);
    s = poll_for(w, it, 150, false);
    CHECK_EQ_INT(s.changed, 0);
    write_text(p, "{\"fixed\": true}");
    s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    CHECK_EQ_INT(s.changed_retry, 0);
    CHECK_EQ_INT(cu_watch_version(w, it), 2);
    cu_watch_destroy(w);
}

TEST(watch, consumer_retry_inotify) { case_consumer_retry(false); }
TEST(watch, consumer_retry_polling) { case_consumer_retry(true); }

static void case_missing(bool polling) {
    const char *mode = polling ? "poll" : "inotify";
    char p[1024];
    path_in(p, sizeof p, mode, "shader.frag");
    unlink(p);
    cu_watch *w = make(polling);
    cu_error err;
    cu_watch_item it = cu_watch_add(w, p, NULL, &err); /* not there yet */
    CHECK(it.id != 0);
    seen s = poll_for(w, it, 30, false);
    CHECK_EQ_INT(s.changed + s.retry, 0);
    write_text(p, "void main() {}");
    s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    /* An editor's unlink-then-create: RETRY once while it is gone, CHANGED when it is back. */
    CHECK(unlink(p) == 0);
    s = poll_for(w, it, 60, false);
    CHECK_EQ_INT(s.retry, 1);
    CHECK_EQ_INT(s.changed, 0);
    write_text(p, "void main() { }");
    s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    CHECK_EQ_INT(cu_watch_version(w, it), 2);
    cu_watch_destroy(w);
}

TEST(watch, missing_file_is_retry_inotify) { case_missing(false); }
TEST(watch, missing_file_is_retry_polling) { case_missing(true); }

static void case_folder(bool polling) {
    const char *mode = polling ? "poll" : "inotify";
    char dir[1024], p[1200];
    path_in(dir, sizeof dir, mode, "cache");
    cu_mkdirs(dir, NULL);
    snprintf(p, sizeof p, "%s/data.1-1", dir);
    cu_mkdirs(p, NULL);
    cu_watch *w = make(polling);
    cu_error err;
    cu_watch_item it = cu_watch_add(w, dir, NULL, &err);
    snprintf(p, sizeof p, "%s/0000000000000001_0.json", dir);
    write_text(p, "{}");
    seen s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    /* A cache hit touches a data folder's time: not a change of the folder. */
    snprintf(p, sizeof p, "%s/data.1-1", dir);
    struct timespec ts[2] = {{1000, 0}, {1000, 0}};
    CHECK(utimensat(AT_FDCWD, p, ts, 0) == 0);
    s = poll_for(w, it, 60, false);
    CHECK_EQ_INT(s.changed, 0);
    snprintf(p, sizeof p, "%s/0000000000000001_0.json", dir);
    CHECK(unlink(p) == 0);
    s = poll_for(w, it, 2000, true);
    CHECK_EQ_INT(s.changed, 1);
    CHECK_EQ_INT(cu_watch_version(w, it), 2);
    cu_watch_destroy(w);
}

TEST(watch, folder_inotify) { case_folder(false); }
TEST(watch, folder_polling) { case_folder(true); }

static void case_latency(bool polling) {
    const char *mode = polling ? "poll" : "inotify";
    char p[1024];
    path_in(p, sizeof p, mode, "latency.json");
    write_text(p, "{}");
    cu_error err;
    cu_watch *w = cu_watch_make(&(cu_watch_desc){.polling = polling}, &err); /* default settle */
    cu_watch_item it = cu_watch_add(w, p, NULL, &err);
    double worst = 0, sum = 0;
    for (int r = 0; r < 5; r++) {
        char text[64];
        snprintf(text, sizeof text, "{\"edit\": %d%*s}", r, r, "");
        write_text(p, text); /* temp + fsync + rename: the new version appears at the rename */
        double t0 = cu_wall_seconds(), t = -1;
        while (cu_wall_seconds() - t0 < 2.0 && t < 0) {
            cu_watch_event ev[4];
            int n = cu_watch_poll(w, ev, 4);
            for (int k = 0; k < n; k++)
                if (ev[k].kind == CU_WATCH_CHANGED) t = cu_wall_seconds() - t0;
            if (t < 0) cu_test_sleep_ms(1);
        }
        CHECK_MSG(t >= 0, "%s: edit %d not seen in 2 s", mode, r);
        if (t > worst) worst = t;
        sum += t;
    }
    CHECK_EQ_INT(cu_watch_version(w, it), 5);
    printf("watch_latency (%s, polling every 1 ms): mean %.1f ms, worst %.1f ms from the rename to CHANGED\n", mode,
           sum / 5 * 1e3, worst * 1e3);
    CHECK(worst < 0.2); /* well inside the 100 ms preview budget for inotify; polling settles 20 ms */
    cu_watch_destroy(w);
}

TEST(watch, latency_inotify) { case_latency(false); }
TEST(watch, latency_polling) { case_latency(true); }

TEST(watch, polling_interval) {
    char p[1024];
    path_in(p, sizeof p, "poll", "interval.json");
    write_text(p, "{}");
    cu_error err;
    cu_watch *w = cu_watch_make(&(cu_watch_desc){.polling = true, .interval_ms = 300, .settle_ms = -1}, &err);
    cu_watch_item it = cu_watch_add(w, p, NULL, &err);
    cu_watch_event ev[4];
    cu_watch_poll(w, ev, 4); /* the first look; the next is due in 300 ms */
    write_text(p, "{\"x\": 1}");
    double t0 = cu_wall_seconds();
    seen s = poll_for(w, it, 100, false);
    CHECK_EQ_INT(s.changed, 0); /* not looked at yet */
    s = poll_for(w, it, 3000, true);
    double dt = cu_wall_seconds() - t0;
    CHECK_EQ_INT(s.changed, 1);
    CHECK_MSG(dt >= 0.29, "seen after %.3f s, before the interval", dt);
    cu_watch_destroy(w);
}
