/* log.c — see log.h. The sink is global and guarded by a mutex so worker threads may log. */
#include "core/log.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static pthread_mutex_t g_log_lock = PTHREAD_MUTEX_INITIALIZER;
static cu_log_sink g_sink;
static void *g_sink_user;
static cu_log_level g_min_level = CU_LOG_INFO;
static bool g_json;

static const char *level_name(cu_log_level l) {
    switch (l) {
    case CU_LOG_DEBUG: return "debug";
    case CU_LOG_INFO: return "info";
    case CU_LOG_WARN: return "warn";
    default: return "error";
    }
}

void cu_error_set(cu_error *err, cu_status status, const char *fmt, ...) {
    if (!err) return;
    err->status = status;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->msg, sizeof err->msg, fmt, ap);
    va_end(ap);
}

void cu_error_clear(cu_error *err) {
    if (!err) return;
    err->status = 0;
    err->msg[0] = 0;
}

void cu_log_set_sink(cu_log_sink sink, void *user) {
    pthread_mutex_lock(&g_log_lock);
    g_sink = sink;
    g_sink_user = user;
    pthread_mutex_unlock(&g_log_lock);
}

void cu_log_set_level(cu_log_level min_level) { g_min_level = min_level; }
void cu_log_set_json(bool on) { g_json = on; }

static void json_escape(FILE *f, const char *s) {
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') fprintf(f, "\\%c", c);
        else if (c < 0x20) fprintf(f, "\\u%04x", c);
        else fputc(c, f);
    }
}

void cu_logv(cu_log_level level, const char *tag, const char *fmt, va_list ap) {
    if (level < g_min_level) return;
    char msg[2048];
    vsnprintf(msg, sizeof msg, fmt, ap);
    pthread_mutex_lock(&g_log_lock);
    if (g_sink) {
        g_sink(level, tag, msg, g_sink_user);
    } else if (g_json) {
        fputs("{\"level\":\"", stderr);
        fputs(level_name(level), stderr);
        fputs("\",\"tag\":\"", stderr);
        json_escape(stderr, tag);
        fputs("\",\"msg\":\"", stderr);
        json_escape(stderr, msg);
        fputs("\"}\n", stderr);
    } else {
        fprintf(stderr, "%s%s: %s\n", level >= CU_LOG_WARN ? (level == CU_LOG_WARN ? "warning: " : "error: ") : "",
                tag, msg);
    }
    pthread_mutex_unlock(&g_log_lock);
}

bool cu_log_json_enabled(void) { return g_json; }

void cu_log_event(cu_log_level level, const char *tag, const char *json_obj, const char *text) {
    if (level < g_min_level) return;
    pthread_mutex_lock(&g_log_lock);
    if (g_sink) g_sink(level, tag, g_json ? json_obj : text, g_sink_user);
    else if (g_json) fprintf(stderr, "%s\n", json_obj);
    else fprintf(stderr, "%s: %s\n", tag, text);
    pthread_mutex_unlock(&g_log_lock);
}

void cu_log(cu_log_level level, const char *tag, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    cu_logv(level, tag, fmt, ap);
    va_end(ap);
}

void cu_check_fail(const char *file, int line, const char *cond, const char *msg) {
    fprintf(stderr, "%s:%d: check failed: %s (%s)\n", file, line, cond, msg ? msg : "");
    abort();
}
