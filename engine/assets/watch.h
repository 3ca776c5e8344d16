/* watch.h — the hot-reload watcher: files and folders, inotify with a polling fallback (docs/caches.md).
 *
 * The runtime watches the scene file, cloud files, shaders and the cache folder. Changes are
 * reported on the caller's thread, once per cu_watch_poll call (once per frame), the way cr's host
 * loop checks timestamps in its update:
 *
 *     cu_watch *w = cu_watch_make(&(cu_watch_desc){0}, &err);
 *     cu_watch_item scene = cu_watch_add(w, "scene.json", &err);
 *     ...each frame:
 *     cu_watch_event ev[16];
 *     int n = cu_watch_poll(w, ev, 16);
 *     for each ev with kind CU_WATCH_CHANGED:
 *         if (reload(ev.path) fails to parse) cu_watch_retry(w, ev.item);  // last good stays
 *
 * Semantics (docs/caches.md):
 *  - A watched file's signature is (exists, size, mtime ns, inode); a folder's is a checksum of
 *    its entries' (name, size, mtime) — non-recursive, which sees the cache folder's records.
 *  - CHANGED is reported once the signature differs from the last reported one and has been
 *    stable: the same at two polls at least settle_ms apart (polling mode), or — with inotify —
 *    the last event for it was a close-after-write or a rename into place. A burst of writes
 *    between polls is one CHANGED. The version counter of the item goes up by one per CHANGED.
 *  - RETRY is reported (at most once per poll per item) while a change is seen but not stable
 *    yet: size/mtime still moving between polls, or the file is missing (an editor's
 *    unlink-then-create); the consumer keeps its last good version. CHANGED follows when stable.
 *  - cu_watch_retry(item): the consumer could not parse what was reported (a half-written file
 *    or a malformed edit). The item is reported CHANGED again when it changes, or after
 *    retry_ms even if it does not, at most max_retries times per change.
 *  - inotify watches the parent folder of a file (so rename-into-place is seen); anything that
 *    cannot be watched by inotify (no inotify, missing folder) is polled.
 * Main thread only (one thread per cu_watch).
 */
#ifndef CU_WATCH_H
#define CU_WATCH_H

#include <stdbool.h>
#include <stdint.h>

#include "core/log.h"

typedef struct cu_watch cu_watch;
typedef struct cu_watch_item { uint32_t id; } cu_watch_item; /* slot + generation; 0 = invalid */

typedef struct cu_watch_desc {
    bool polling;       /* true: never use inotify (mtime+size polling only) */
    int settle_ms;      /* polling: minimum time a change must be stable; 0: 20, < 0: none */
    int retry_ms;       /* after cu_watch_retry; 0: 250 */
    int max_retries;    /* 0: 5 */
    int interval_ms;    /* polled items are looked at no more often than this; 0: at every poll
                           (a large folder costs a stat per entry per look) */
} cu_watch_desc;

typedef enum cu_watch_kind {
    CU_WATCH_CHANGED = 1, /* stable new content: reload it now */
    CU_WATCH_RETRY = 2,   /* changing or missing: keep the last good version, wait */
} cu_watch_kind;

typedef struct cu_watch_event {
    cu_watch_item item;
    cu_watch_kind kind;
    const char *path;    /* as given to cu_watch_add; valid while the item is watched */
    uint32_t version;    /* the item's version after this event */
    bool exists;
    bool is_retry;       /* CHANGED re-reported because of cu_watch_retry */
    void *user;
} cu_watch_event;

cu_watch *cu_watch_make(const cu_watch_desc *d, cu_error *err);
void cu_watch_destroy(cu_watch *w);
cu_watch_desc cu_watch_query_desc(const cu_watch *w);
/* True when inotify is in use (false in polling mode or when inotify is unavailable). */
bool cu_watch_uses_inotify(const cu_watch *w);

/* Watch a file or folder (it need not exist yet). Returns {0} + err on a bad path. */
cu_watch_item cu_watch_add(cu_watch *w, const char *path, void *user, cu_error *err);
void cu_watch_remove(cu_watch *w, cu_watch_item item);
/* Fill up to cap events (each item at most once); returns the count. Never blocks. */
int cu_watch_poll(cu_watch *w, cu_watch_event *out, int cap);
/* The consumer could not use the reported content: report it again (see above). */
void cu_watch_retry(cu_watch *w, cu_watch_item item);
uint32_t cu_watch_version(const cu_watch *w, cu_watch_item item); /* 0 for a stale handle */
/* Items watched by polling (all of them in polling mode). */
int cu_watch_polled_count(const cu_watch *w);

#endif
