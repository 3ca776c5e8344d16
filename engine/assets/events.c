/* events.c — see events.h. Formatting is bounded (a line is at most 2 KiB; longer string values
 * are cut), so an event never allocates and can be emitted from any thread. */
#include "assets/events.h"

#include <inttypes.h>
#include <math.h>
#include <pthread.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

#include "core/log.h"
#include "core/util.h"

typedef struct ev_buf {
    char *p;
    int cap, len;
} ev_buf;

static void put_raw(ev_buf *b, const char *s) {
    for (; *s && b->len < b->cap - 1; s++) b->p[b->len++] = *s;
    b->p[b->len] = 0;
}

static void put_fmt(ev_buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void put_fmt(ev_buf *b, const char *fmt, ...) {
    char tmp[64];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    put_raw(b, tmp);
}

static void put_json_string(ev_buf *b, const char *s) {
    put_raw(b, "\"");
    for (; *s && b->len < b->cap - 8; s++) {
        unsigned char c = (unsigned char)*s;
        char esc[8];
        if (c == '"' || c == '\\') snprintf(esc, sizeof esc, "\\%c", c);
        else if (c < 0x20) snprintf(esc, sizeof esc, "\\u%04x", c);
        else snprintf(esc, sizeof esc, "%c", c);
        put_raw(b, esc);
    }
    put_raw(b, "\"");
}

int cu_event_format_json(char *dst, int cap, const char *name, double t, const cu_event_field *fields, int n) {
    if (cap <= 0) return 0;
    ev_buf b = {dst, cap, 0};
    dst[0] = 0;
    put_raw(&b, "{\"event\":");
    put_json_string(&b, name ? name : "");
    put_fmt(&b, ",\"t\":%.6f", t);
    for (int i = 0; i < n; i++) {
        const cu_event_field *f = &fields[i];
        put_raw(&b, ",");
        put_json_string(&b, f->key ? f->key : "");
        put_raw(&b, ":");
        switch (f->type) {
        case CU_EVT_STR:
            if (f->s) put_json_string(&b, f->s);
            else put_raw(&b, "null");
            break;
        case CU_EVT_INT: put_fmt(&b, "%" PRId64, f->i); break;
        case CU_EVT_NUM:
            if (isfinite(f->f)) put_fmt(&b, "%.9g", f->f);
            else put_raw(&b, "null");
            break;
        case CU_EVT_HASH: put_fmt(&b, "\"%016" PRIx64 "\"", f->h); break;
        case CU_EVT_BOOL: put_raw(&b, f->i ? "true" : "false"); break;
        }
    }
    /* Always close the object, even when cut short. */
    if (b.len > cap - 2) b.len = cap - 2;
    b.p[b.len++] = '}';
    b.p[b.len] = 0;
    return b.len;
}

static int format_text(char *dst, int cap, const char *name, const cu_event_field *fields, int n) {
    ev_buf b = {dst, cap, 0};
    dst[0] = 0;
    put_raw(&b, name ? name : "");
    for (int i = 0; i < n; i++) {
        const cu_event_field *f = &fields[i];
        put_raw(&b, " ");
        put_raw(&b, f->key ? f->key : "");
        put_raw(&b, "=");
        switch (f->type) {
        case CU_EVT_STR: put_raw(&b, f->s ? f->s : "null"); break;
        case CU_EVT_INT: put_fmt(&b, "%" PRId64, f->i); break;
        case CU_EVT_NUM: put_fmt(&b, "%.9g", f->f); break;
        case CU_EVT_HASH: put_fmt(&b, "%016" PRIx64, f->h); break;
        case CU_EVT_BOOL: put_raw(&b, f->i ? "true" : "false"); break;
        }
    }
    return b.len;
}

static pthread_once_t g_once = PTHREAD_ONCE_INIT;
static double g_t0;
static void init_t0(void) { g_t0 = cu_wall_seconds(); }

void cu_event(const char *name, const cu_event_field *fields, int n) {
    pthread_once(&g_once, init_t0);
    if (!fields) n = 0;
    char json[2048], text[2048];
    cu_event_format_json(json, sizeof json, name, cu_wall_seconds() - g_t0, fields, n);
    format_text(text, sizeof text, name, fields, n);
    cu_log_event(cu_log_json_enabled() ? CU_LOG_INFO : CU_LOG_DEBUG, "EVENT", json, text);
}
