/* log.h — levelled, tagged logging and the one error convention of the engine.
 *
 * Every message carries an upper-case subsystem tag ("SCENE", "BAKE", ...) and a level. A sink
 * hook lets tests capture exact messages and lets an embedding game route them; the default sink
 * writes "LEVEL TAG: message" to stderr. With cu_log_set_json(true) each message is one JSON
 * object per line instead (the --log-json flag), so tools can follow events.
 *
 * Errors: functions that can fail on user input return a cu_status (0 = ok) and fill a cu_error
 * with a message; they never abort. Programmer mistakes use CU_CHECK, which aborts.
 */
#ifndef CU_LOG_H
#define CU_LOG_H

#include <stdarg.h>
#include <stdbool.h>

typedef enum cu_log_level {
    CU_LOG_DEBUG = 0,
    CU_LOG_INFO = 1,
    CU_LOG_WARN = 2,
    CU_LOG_ERROR = 3,
} cu_log_level;

/* Exit codes of docs/contract.md §6.3. */
enum {
    CU_EXIT_OK = 0,
    CU_EXIT_CHECK = 1,  /* a check or assertion failed */
    CU_EXIT_INPUT = 2,  /* bad input: message names file:line:column or the flag */
    CU_EXIT_IO = 3,     /* internal or I/O failure */
};

typedef int cu_status; /* 0 ok, otherwise one of CU_EXIT_* */

/* A failure report: the status and a human-readable message (file:line:col: ... for input). */
typedef struct cu_error {
    cu_status status;
    char msg[512];
} cu_error;

void cu_error_set(cu_error *err, cu_status status, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
void cu_error_clear(cu_error *err);

typedef void (*cu_log_sink)(cu_log_level level, const char *tag, const char *msg, void *user);

void cu_log_set_sink(cu_log_sink sink, void *user); /* NULL restores the stderr sink */
void cu_log_set_level(cu_log_level min_level);
void cu_log_set_json(bool on);
void cu_log(cu_log_level level, const char *tag, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
void cu_logv(cu_log_level level, const char *tag, const char *fmt, va_list ap);
/* Structured events (engine/assets/events.h): `json_obj` is one complete JSON object. In JSON mode
 * it is written as its own line; otherwise `text` is logged as a normal message. A sink receives
 * json_obj in JSON mode, else text. */
bool cu_log_json_enabled(void);
void cu_log_event(cu_log_level level, const char *tag, const char *json_obj, const char *text);

#define CU_DEBUG(tag, ...) cu_log(CU_LOG_DEBUG, tag, __VA_ARGS__)
#define CU_INFO(tag, ...) cu_log(CU_LOG_INFO, tag, __VA_ARGS__)
#define CU_WARN(tag, ...) cu_log(CU_LOG_WARN, tag, __VA_ARGS__)
#define CU_ERROR(tag, ...) cu_log(CU_LOG_ERROR, tag, __VA_ARGS__)

/* Programmer mistakes only (never user input): print and abort. */
void cu_check_fail(const char *file, int line, const char *cond, const char *msg);
#define CU_CHECK(cond, msg) \
    do { if (!(cond)) cu_check_fail(__FILE__, __LINE__, #cond, msg); } while (0)

#endif
