/* junit.c — JUnit XML for a playthrough report (one testsuite, one testcase per assertion), the
 * shape CI servers read: failures and unavailable checks are <failure> elements with the message. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "playthrough/play.h"

typedef struct sbuf {
    char *p;
    size_t n, cap;
    bool oom;
} sbuf;

static void put(sbuf *b, const char *s, size_t n) {
    if (b->oom) return;
    if (b->n + n + 1 > b->cap) {
        size_t nc = (b->n + n + 1) * 2;
        char *q = realloc(b->p, nc);
        if (!q) {
            b->oom = true;
            return;
        }
        b->p = q;
        b->cap = nc;
    }
    memcpy(b->p + b->n, s, n);
    b->n += n;
    b->p[b->n] = 0;
}

static void puts_(sbuf *b, const char *s) { put(b, s, strlen(s)); }

static void putf(sbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void putf(sbuf *b, const char *fmt, ...) {
    char tmp[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    puts_(b, tmp);
}

/* XML attribute/text escape; control characters other than tab/newline are dropped (invalid XML). */
static void esc(sbuf *b, const char *s) {
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        switch (c) {
        case '&': puts_(b, "&amp;"); break;
        case '<': puts_(b, "&lt;"); break;
        case '>': puts_(b, "&gt;"); break;
        case '"': puts_(b, "&quot;"); break;
        case '\'': puts_(b, "&apos;"); break;
        default:
            if (c < 32 && c != '\t' && c != '\n') break;
            put(b, s, 1);
        }
    }
}

cu_status cu_play_write_junit(const cu_play_report *r, const char *path, cu_error *err) {
    sbuf b = {0};
    puts_(&b, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites>\n  <testsuite name=\"");
    esc(&b, r->script);
    putf(&b, "\" tests=\"%d\" failures=\"%d\" errors=\"0\" skipped=\"0\" time=\"%.3f\">\n", r->count,
         r->failed + r->unavailable, r->wall_s);
    for (int i = 0; i < r->count; i++) {
        const cu_play_item *it = &r->items[i];
        puts_(&b, "    <testcase classname=\"play.");
        esc(&b, r->script);
        puts_(&b, "\" name=\"");
        esc(&b, it->name);
        putf(&b, "\" time=\"%.3f\"", it->seconds);
        if (it->outcome == CU_PLAY_PASSED) {
            puts_(&b, ">\n      <system-out>");
            esc(&b, it->message);
            puts_(&b, "</system-out>\n    </testcase>\n");
        } else {
            puts_(&b, ">\n      <failure type=\"");
            puts_(&b, it->outcome == CU_PLAY_FAILED ? "failed" : "unavailable");
            puts_(&b, "\" message=\"");
            esc(&b, it->message);
            puts_(&b, "\">");
            esc(&b, it->message);
            puts_(&b, "</failure>\n    </testcase>\n");
        }
    }
    puts_(&b, "  </testsuite>\n</testsuites>\n");
    if (b.oom) {
        free(b.p);
        cu_error_set(err, CU_EXIT_IO, "junit: out of memory");
        return CU_EXIT_IO;
    }
    cu_status st = cu_write_file_atomic(path, b.p, b.n, err);
    free(b.p);
    return st;
}
