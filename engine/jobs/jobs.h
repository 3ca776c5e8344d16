/* jobs.h — the background job system: a fixed pool of worker threads, a priority queue,
 * cancellation by handle or by key, and a completion queue the main thread drains once per frame
 * (it carries the bakes of paper §5 off the frame).
 *
 * Usage:
 *     cu_jobs_setup(&(cu_jobs_desc){0});                 // threads = cores - 1, at least 1
 *     cu_job j = cu_jobs_submit(&(cu_job_desc){
 *         .run = bake_view, .done = swap_in_view, .drop = free_view_work,
 *         .data = work, .priority = 10, .key = cloud_id << 32 | cloud_generation});
 *     ...each frame: cu_jobs_dowork(0, 0.002);           // at most 2 ms of callbacks
 *     ...a cloud was edited: cu_jobs_cancel_key(old_key);  // its stale views are never shown
 *     cu_jobs_shutdown();
 *
 * Model: a job is pending → running → done | failed | cancelled. Workers take the pending job of
 * highest priority (FIFO among equal priorities) and call run() on the worker thread. The result
 * is posted to the completion queue; cu_jobs_dowork, on the caller's thread, calls done() for a
 * job that finished (done or failed) and drop() for a job that was cancelled. Exactly one of the
 * two runs, once, for every submitted job (also at shutdown, where everything not yet delivered
 * is dropped). A cancel that comes at any time before delivery wins: the job's result is never
 * delivered, even if run() had already returned; a running job keeps running unless it polls
 * cu_job_cancelled(ctx) and stops early.
 *
 * Thread rules: run() must not touch the ECS world or anything the main thread owns; it writes
 * only into its own data. done()/drop() run on the thread that calls cu_jobs_dowork (the main
 * thread), where applying results to the world is safe. Submit, cancel and state queries may be
 * called from any thread, including from inside run() and the callbacks. setup/shutdown/dowork
 * belong to one thread.
 *
 * Handles: cu_job is a 16-bit slot index + 16-bit generation (never 0). A handle keeps reporting
 * its final state after delivery until its slot is reused; then cu_jobs_state says INVALID.
 */
#ifndef CU_JOBS_H
#define CU_JOBS_H

#include <stdbool.h>
#include <stdint.h>

#include "core/log.h"

typedef struct cu_job { uint32_t id; } cu_job;

typedef enum cu_job_state {
    CU_JOB_INVALID = 0, /* 0 handle, never submitted, or its slot was reused */
    CU_JOB_PENDING,
    CU_JOB_RUNNING,
    CU_JOB_DONE,
    CU_JOB_FAILED,
    CU_JOB_CANCELLED,
} cu_job_state;

const char *cu_job_state_name(cu_job_state s);

/* What run() sees: its handle, the worker it runs on, the cancel flag and an error to fill. */
typedef struct cu_job_ctx {
    cu_job job;
    int worker;    /* 0 .. threads-1 */
    cu_error err;  /* fill on failure; handed to done() */
    void *slot_;   /* private */
} cu_job_ctx;

/* Worker thread: returns 0 (done) or a CU_EXIT_* status (failed). */
typedef cu_status (*cu_job_run_fn)(cu_job_ctx *ctx, void *data);
/* Main thread, from cu_jobs_dowork: state is CU_JOB_DONE or CU_JOB_FAILED (err says why). */
typedef void (*cu_job_done_fn)(cu_job job, cu_job_state state, void *data, const cu_error *err);
/* Main thread: the job was cancelled; release data, never use a result. */
typedef void (*cu_job_drop_fn)(cu_job job, void *data);

typedef struct cu_job_desc {
    cu_job_run_fn run;     /* required */
    cu_job_done_fn done;   /* optional */
    cu_job_drop_fn drop;   /* optional */
    void *data;
    int priority;          /* higher runs first; FIFO among equals */
    uint64_t key;          /* for cu_jobs_cancel_key; 0 = none (e.g. cloud id << 32 | generation) */
    const char *name;      /* static string, for logs */
} cu_job_desc;

typedef struct cu_jobs_desc {
    int threads;           /* 0 = cores - 1 (at least 1); capped at CU_JOBS_MAX_THREADS */
    /* How much lower than the caller the workers run, in nice steps (Linux; elsewhere ignored):
     * 0 = CU_JOBS_NICE, < 0 = the caller's priority. Background bakes then take the CPU the
     * frame leaves and yield it when the frame (and the GL driver's threads) want it. */
    int nice;
} cu_jobs_desc;

#define CU_JOBS_NICE 10

#define CU_JOBS_MAX_THREADS 64
#define CU_JOBS_MAX_IN_FLIGHT 65536 /* submitted and not yet delivered, plus recently finished */

cu_jobs_desc cu_jobs_desc_defaults(const cu_jobs_desc *desc);
/* Start the workers. Returns 0, or CU_EXIT_IO (logged) when threads cannot be started. */
cu_status cu_jobs_setup(const cu_jobs_desc *desc);
/* Drop every pending job, flag running ones as cancelled, join the workers, then run drop() for
 * everything not yet delivered. Safe to call when not set up. */
void cu_jobs_shutdown(void);
bool cu_jobs_valid(void);
int cu_jobs_threads(void);

/* Queue a job; {0} (logged) when not set up, shutting down, or out of slots. */
cu_job cu_jobs_submit(const cu_job_desc *desc);
/* Cancel one job; true if it had not been delivered yet (its result never will be). */
bool cu_jobs_cancel(cu_job job);
/* Cancel every undelivered job with this key; returns how many. */
int cu_jobs_cancel_key(uint64_t key);
cu_job_state cu_jobs_state(cu_job job);

/* Worker side: whether this job was cancelled (poll in long loops and return early). */
bool cu_job_cancelled(const cu_job_ctx *ctx);

/* Deliver completions on this thread: up to max_items (0 = no limit) and while less than
 * budget_s seconds have passed (0 = no limit; at least one item is delivered when any is ready).
 * Returns callbacks run. Never blocks on workers. */
int cu_jobs_dowork(int max_items, double budget_s);
/* Block until nothing is outstanding (every job delivered) or timeout_s passes, delivering as
 * results arrive. Returns true when nothing is outstanding. For tools and tests, not frames. */
bool cu_jobs_flush(double timeout_s);
/* Submitted and not yet delivered. */
int cu_jobs_outstanding(void);

typedef struct cu_jobs_stats {
    uint64_t submitted, delivered, failed, dropped; /* delivered counts done + failed */
    uint64_t cancelled_running; /* cancelled while run() was in progress or after it returned */
} cu_jobs_stats;
cu_jobs_stats cu_jobs_get_stats(void);

#endif
