/* watch.c — see watch.h. inotify is only a hint of which items to look at and whether the writer
 * has finished (close-after-write, rename into place); what is reported always comes from a
 * fresh stat signature, so the two modes report the same things, inotify just sooner and cheaper. */
#include "assets/watch.h"

#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/inotify.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/util.h"

#define WATCH_MASK                                                                                           \
    (IN_CREATE | IN_DELETE | IN_MODIFY | IN_CLOSE_WRITE | IN_MOVED_FROM | IN_MOVED_TO | IN_ATTRIB |        \
     IN_DELETE_SELF | IN_MOVE_SELF)

typedef struct wsig {
    bool exists, is_dir;
    uint64_t size, ino;
    int64_t mtime_ns;
    uint64_t listing; /* folders: checksum of the entries */
} wsig;

typedef struct witem {
    bool used;
    uint16_t gen;
    char *path, *dir, *base;
    void *user;
    int wd;            /* inotify watch (parent folder of a file, or the folder itself); -1 = polled */
    bool self_watch;   /* wd watches the item itself (a folder) */
    wsig reported;     /* what the consumer has (last CHANGED, or the state at add) */
    wsig seen;         /* at the last look */
    double seen_t;     /* when `seen` last changed */
    bool pending;      /* seen != reported, not reported CHANGED yet */
    bool dirty;        /* inotify events since the last poll */
    bool complete;     /* the last inotify event says the writer is done */
    bool missing_told; /* RETRY for a missing file already reported */
    double next_look;  /* polled items: not before this time */
    double retry_at;   /* > 0: re-report CHANGED at this time (cu_watch_retry) */
    int retries_left;
    uint32_t version;
} witem;

struct cu_watch {
    cu_watch_desc desc;
    int fd; /* inotify, -1 = polling */
    witem *items;
    int nitems;
};

static uint64_t fnv(const void *p, size_t n, uint64_t h) {
    const unsigned char *b = p;
    for (size_t i = 0; i < n; i++) h = (h ^ b[i]) * 0x100000001b3ull;
    return h;
}

static int cmp_u64(const void *a, const void *b) {
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return x < y ? -1 : x > y;
}

/* A folder's listing: per entry a hash of (name, and for files size + mtime); subfolders by name
 * only, so a cache hit touching a data folder's time is not a change. Order-independent. */
static uint64_t listing_sig(const char *path) {
    DIR *dh = opendir(path);
    if (!dh) return 0;
    uint64_t *hs = NULL;
    size_t n = 0, cap = 0;
    struct dirent *de;
    char p[4096];
    while ((de = readdir(dh))) {
        if (!strcmp(de->d_name, ".") || !strcmp(de->d_name, "..")) continue;
        uint64_t h = fnv(de->d_name, strlen(de->d_name), 0xcbf29ce484222325ull);
        snprintf(p, sizeof p, "%s/%s", path, de->d_name);
        struct stat sb;
        if (stat(p, &sb) == 0 && !S_ISDIR(sb.st_mode)) {
            int64_t m = (int64_t)sb.st_mtim.tv_sec * 1000000000 + sb.st_mtim.tv_nsec;
            uint64_t sz = (uint64_t)sb.st_size;
            h = fnv(&m, sizeof m, h);
            h = fnv(&sz, sizeof sz, h);
        }
        if (n == cap) {
            cap = cap ? cap * 2 : 64;
            uint64_t *nh = realloc(hs, cap * sizeof *nh);
            if (!nh) break;
            hs = nh;
        }
        hs[n++] = h;
    }
    closedir(dh);
    qsort(hs, n, sizeof *hs, cmp_u64);
    uint64_t h = fnv(&n, sizeof n, 0xcbf29ce484222325ull);
    if (hs) h = fnv(hs, n * sizeof *hs, h);
    free(hs);
    return h;
}

static wsig take_sig(const char *path) {
    wsig s = {0};
    struct stat sb;
    if (stat(path, &sb) != 0) return s;
    s.exists = true;
    s.is_dir = S_ISDIR(sb.st_mode);
    s.ino = (uint64_t)sb.st_ino;
    if (s.is_dir) {
        s.listing = listing_sig(path);
    } else {
        s.size = (uint64_t)sb.st_size;
        s.mtime_ns = (int64_t)sb.st_mtim.tv_sec * 1000000000 + sb.st_mtim.tv_nsec;
    }
    return s;
}

static bool sig_eq(wsig a, wsig b) {
    if (a.exists != b.exists) return false;
    if (!a.exists) return true;
    return a.is_dir == b.is_dir && a.size == b.size && a.ino == b.ino && a.mtime_ns == b.mtime_ns &&
           a.listing == b.listing;
}

cu_watch *cu_watch_make(const cu_watch_desc *d, cu_error *err) {
    cu_watch *w = calloc(1, sizeof *w);
    if (!w) {
        cu_error_set(err, CU_EXIT_IO, "WATCH: out of memory");
        return NULL;
    }
    w->desc = d ? *d : (cu_watch_desc){0};
    if (w->desc.settle_ms == 0) w->desc.settle_ms = 20;
    if (w->desc.settle_ms < 0) w->desc.settle_ms = 0;
    if (w->desc.retry_ms <= 0) w->desc.retry_ms = 250;
    if (w->desc.max_retries <= 0) w->desc.max_retries = 5;
    if (w->desc.interval_ms < 0) w->desc.interval_ms = 0;
    w->fd = -1;
    if (!w->desc.polling) {
        w->fd = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
        if (w->fd < 0) CU_WARN("WATCH", "inotify unavailable (%s): polling", strerror(errno));
    }
    return w;
}

static bool wd_in_use(const cu_watch *w, int wd, int except) {
    for (int i = 0; i < w->nitems; i++)
        if (i != except && w->items[i].used && w->items[i].wd == wd) return true;
    return false;
}

static void item_free(cu_watch *w, int i) {
    witem *it = &w->items[i];
    if (w->fd >= 0 && it->wd >= 0 && !wd_in_use(w, it->wd, i)) inotify_rm_watch(w->fd, it->wd);
    free(it->path);
    free(it->dir);
    free(it->base);
    uint16_t g = it->gen;
    memset(it, 0, sizeof *it);
    it->gen = g;
    it->wd = -1;
}

void cu_watch_destroy(cu_watch *w) {
    if (!w) return;
    for (int i = 0; i < w->nitems; i++)
        if (w->items[i].used) item_free(w, i);
    if (w->fd >= 0) close(w->fd);
    free(w->items);
    free(w);
}

cu_watch_desc cu_watch_query_desc(const cu_watch *w) { return w->desc; }
bool cu_watch_uses_inotify(const cu_watch *w) { return w->fd >= 0; }

int cu_watch_polled_count(const cu_watch *w) {
    int n = 0;
    for (int i = 0; i < w->nitems; i++)
        if (w->items[i].used && w->items[i].wd < 0) n++;
    return n;
}

static witem *item_get(const cu_watch *w, cu_watch_item h) {
    int slot = (int)(h.id & 0xffff) - 1;
    if (h.id == 0 || slot < 0 || slot >= w->nitems) return NULL;
    witem *it = &w->items[slot];
    if (!it->used || it->gen != (uint16_t)(h.id >> 16)) return NULL;
    return it;
}

static void attach_inotify(cu_watch *w, witem *it) {
    it->wd = -1;
    it->self_watch = false;
    if (w->fd < 0) return;
    struct stat sb;
    if (stat(it->path, &sb) == 0 && S_ISDIR(sb.st_mode)) {
        it->wd = inotify_add_watch(w->fd, it->path, WATCH_MASK);
        it->self_watch = it->wd >= 0;
    } else {
        it->wd = inotify_add_watch(w->fd, it->dir, WATCH_MASK | IN_ONLYDIR);
    }
}

cu_watch_item cu_watch_add(cu_watch *w, const char *path, void *user, cu_error *err) {
    if (!path || !*path || strlen(path) >= 4000) {
        cu_error_set(err, CU_EXIT_INPUT, "WATCH: bad path");
        return (cu_watch_item){0};
    }
    int slot = -1;
    for (int i = 0; i < w->nitems; i++)
        if (!w->items[i].used) {
            slot = i;
            break;
        }
    if (slot < 0) {
        if (w->nitems >= 0xfffe) {
            cu_error_set(err, CU_EXIT_INPUT, "WATCH: too many items");
            return (cu_watch_item){0};
        }
        witem *ni = realloc(w->items, (size_t)(w->nitems + 1) * sizeof *ni);
        if (!ni) {
            cu_error_set(err, CU_EXIT_IO, "WATCH: out of memory");
            return (cu_watch_item){0};
        }
        w->items = ni;
        memset(&ni[w->nitems], 0, sizeof *ni);
        ni[w->nitems].wd = -1;
        slot = w->nitems++;
    }
    witem *it = &w->items[slot];
    uint16_t g = (uint16_t)(it->gen + 1 ? it->gen + 1 : 1);
    memset(it, 0, sizeof *it);
    it->gen = g;
    it->used = true;
    it->user = user;
    it->path = strdup(path);
    /* Strip trailing slashes for the parent/base split. */
    char *tmp = strdup(path);
    if (!it->path || !tmp) {
        free(tmp);
        it->used = false;
        free(it->path);
        cu_error_set(err, CU_EXIT_IO, "WATCH: out of memory");
        return (cu_watch_item){0};
    }
    size_t l = strlen(tmp);
    while (l > 1 && tmp[l - 1] == '/') tmp[--l] = 0;
    char *slash = strrchr(tmp, '/');
    if (!slash) {
        it->dir = strdup(".");
        it->base = strdup(tmp);
    } else {
        it->base = strdup(slash + 1);
        if (slash == tmp) slash[1] = 0;
        else *slash = 0;
        it->dir = strdup(tmp);
    }
    free(tmp);
    it->reported = it->seen = take_sig(path);
    it->seen_t = cu_wall_seconds();
    it->complete = true;
    attach_inotify(w, it);
    return (cu_watch_item){(uint32_t)it->gen << 16 | (uint32_t)(slot + 1)};
}

void cu_watch_remove(cu_watch *w, cu_watch_item h) {
    witem *it = item_get(w, h);
    if (it) item_free(w, (int)(it - w->items));
}

void cu_watch_retry(cu_watch *w, cu_watch_item h) {
    witem *it = item_get(w, h);
    if (!it) return;
    if (it->retries_left > 0) {
        it->retries_left--;
        it->retry_at = cu_wall_seconds() + w->desc.retry_ms * 1e-3;
    } else {
        it->retry_at = 0; /* give up until the file changes again */
    }
}

uint32_t cu_watch_version(const cu_watch *w, cu_watch_item h) {
    witem *it = item_get(w, h);
    return it ? it->version : 0;
}

static void drain_inotify(cu_watch *w) {
    if (w->fd < 0) return;
    char buf[8192] __attribute__((aligned(__alignof__(struct inotify_event))));
    for (;;) {
        ssize_t n = read(w->fd, buf, sizeof buf);
        if (n <= 0) break; /* EAGAIN: nothing more */
        for (char *p = buf; p < buf + n;) {
            struct inotify_event *ev = (struct inotify_event *)p;
            p += sizeof *ev + ev->len;
            if (ev->mask & IN_Q_OVERFLOW) {
                /* Lost events: look at everything, judge by stability. */
                for (int i = 0; i < w->nitems; i++) {
                    w->items[i].dirty = true;
                    w->items[i].complete = false;
                }
                continue;
            }
            for (int i = 0; i < w->nitems; i++) {
                witem *it = &w->items[i];
                if (!it->used || it->wd != ev->wd) continue;
                if (ev->mask & IN_IGNORED) {
                    it->wd = -1; /* the folder went away: poll from now on */
                    it->dirty = true;
                    continue;
                }
                if (!it->self_watch && (!ev->len || strcmp(ev->name, it->base) != 0)) continue;
                if (it->self_watch && (ev->mask & (IN_DELETE_SELF | IN_MOVE_SELF))) {
                    inotify_rm_watch(w->fd, it->wd);
                    it->wd = -1;
                }
                it->dirty = true;
                if (ev->mask & (IN_MODIFY | IN_CREATE)) it->complete = (ev->mask & IN_ISDIR) != 0;
                else if (ev->mask & (IN_CLOSE_WRITE | IN_MOVED_TO | IN_DELETE | IN_MOVED_FROM)) it->complete = true;
            }
        }
    }
}

int cu_watch_poll(cu_watch *w, cu_watch_event *out, int cap) {
    drain_inotify(w);
    double now = cu_wall_seconds();
    double settle = w->desc.settle_ms * 1e-3;
    int n = 0;
    for (int i = 0; i < w->nitems && n < cap; i++) {
        witem *it = &w->items[i];
        if (!it->used) continue;
        bool by_inotify = it->wd >= 0;
        bool look = by_inotify ? (it->dirty || it->pending || it->retry_at > 0) : now >= it->next_look;
        if (!look) continue;
        if (!by_inotify) it->next_look = now + w->desc.interval_ms * 1e-3;
        bool had_events = it->dirty;
        bool complete = it->complete;
        it->dirty = false;
        /* A missing item's folder may have appeared: try inotify again. */
        if (!by_inotify && w->fd >= 0) attach_inotify(w, it);
        wsig cur = take_sig(it->path);
        bool moved = !sig_eq(cur, it->seen);
        if (moved) {
            it->seen = cur;
            it->seen_t = now;
        }
        cu_watch_kind kind = 0;
        bool is_retry = false;
        if (sig_eq(cur, it->reported)) {
            it->pending = false;
            it->missing_told = false;
            if (it->retry_at > 0 && now >= it->retry_at) {
                it->retry_at = 0;
                kind = CU_WATCH_CHANGED;
                is_retry = true;
            }
        } else if (!cur.exists) {
            /* Gone (or between an editor's unlink and create): keep the last good version. */
            it->pending = true;
            if (!it->missing_told) {
                it->missing_told = true;
                kind = CU_WATCH_RETRY;
            }
        } else {
            bool was_pending = it->pending;
            it->pending = true;
            it->missing_told = false;
            bool stable;
            if (by_inotify && had_events) stable = complete;
            else stable = !moved && now - it->seen_t >= settle;
            if (stable) {
                kind = CU_WATCH_CHANGED;
                it->reported = cur;
                it->pending = false;
                it->version++;
                it->retries_left = w->desc.max_retries;
                it->retry_at = 0;
            } else if ((moved && was_pending) || (by_inotify && had_events)) {
                kind = CU_WATCH_RETRY; /* still being written */
            }
        }
        if (kind) {
            out[n++] = (cu_watch_event){.item = {(uint32_t)it->gen << 16 | (uint32_t)(i + 1)},
                                        .kind = kind,
                                        .path = it->path,
                                        .version = it->version,
                                        .exists = cur.exists,
                                        .is_retry = is_retry,
                                        .user = it->user};
        }
    }
    return n;
}
