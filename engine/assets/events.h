/* events.h — structured events for --log-json (docs/caches.md): one JSON object per line.
 *
 * The runtime, the bake and the caches report what happens (reload, bake-queued, bake-done,
 * bake-cancelled, texture-swapped, cache-hit, cache-miss, ...) through cu_event, so tests and
 * tools can follow a run by reading stderr line by line:
 *     CU_EVENT(CU_EV_CACHE_HIT, CU_EVF_HASH("hash", h), CU_EVF_INT("level", 0));
 * prints, with cu_log_set_json(true),
 *     {"event":"cache-hit","t":0.042137,"hash":"00ab...","level":0}
 * ("t": seconds since the first event of the process). Without JSON mode the same event is a
 * debug message "EVENT: cache-hit hash=00ab... level=0". Events go through core/log, so a
 * capturing sink sees them (tag "EVENT"). Thread-safe.
 */
#ifndef CU_EVENTS_H
#define CU_EVENTS_H

#include <stdint.h>

/* The event names tools rely on. */
#define CU_EV_RELOAD "reload"
#define CU_EV_RELOAD_RETRY "reload-retry"
#define CU_EV_RELOAD_FAILED "reload-failed"
#define CU_EV_BAKE_QUEUED "bake-queued"
#define CU_EV_BAKE_DONE "bake-done"
#define CU_EV_BAKE_CANCELLED "bake-cancelled"
#define CU_EV_TEXTURE_SWAPPED "texture-swapped"
#define CU_EV_CACHE_HIT "cache-hit"
#define CU_EV_CACHE_MISS "cache-miss"
#define CU_EV_CACHE_CORRUPT "cache-corrupt"
#define CU_EV_CACHE_PUT "cache-put"
#define CU_EV_CACHE_EVICT "cache-evict"

typedef enum cu_event_type { CU_EVT_STR, CU_EVT_INT, CU_EVT_NUM, CU_EVT_HASH, CU_EVT_BOOL } cu_event_type;

typedef struct cu_event_field {
    const char *key;
    cu_event_type type;
    const char *s;   /* CU_EVT_STR (NULL prints null) */
    int64_t i;       /* CU_EVT_INT, CU_EVT_BOOL */
    double f;        /* CU_EVT_NUM (non-finite prints null) */
    uint64_t h;      /* CU_EVT_HASH: 16 hex digits */
} cu_event_field;

#define CU_EVF_STR(k, v) ((cu_event_field){.key = (k), .type = CU_EVT_STR, .s = (v)})
#define CU_EVF_INT(k, v) ((cu_event_field){.key = (k), .type = CU_EVT_INT, .i = (int64_t)(v)})
#define CU_EVF_NUM(k, v) ((cu_event_field){.key = (k), .type = CU_EVT_NUM, .f = (double)(v)})
#define CU_EVF_HASH(k, v) ((cu_event_field){.key = (k), .type = CU_EVT_HASH, .h = (uint64_t)(v)})
#define CU_EVF_BOOL(k, v) ((cu_event_field){.key = (k), .type = CU_EVT_BOOL, .i = (v) ? 1 : 0})

/* Emit one event with n fields (fields may be NULL when n is 0). */
void cu_event(const char *name, const cu_event_field *fields, int n);
#define CU_EVENT(name, ...)                                                                        \
    cu_event((name), (const cu_event_field[]){__VA_ARGS__},                                        \
             (int)(sizeof((const cu_event_field[]){__VA_ARGS__}) / sizeof(cu_event_field)))

/* Format the event's JSON object into dst (bounded, always NUL-terminated); returns its length.
 * Used by cu_event and by tests. */
int cu_event_format_json(char *dst, int cap, const char *name, double t, const cu_event_field *fields, int n);

#endif
