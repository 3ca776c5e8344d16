/* jobs.c — worker pool, priority heap, cancellation and the completion queue (jobs.h).
 *
 * One mutex guards all shared state; workers hold it only to take a job and to post its result,
 * never while run() executes, so contention stays at two short critical sections per job. Slots
 * live in fixed pages that are never moved while the system is up, which is what lets a worker
 * read its job's descriptor and poll its cancel flag without the lock. A slot is reused only
 * after its job was delivered, FIFO and only once a reserve of freed slots has built up, so a
 * finished handle keeps answering cu_jobs_state for a while.
 *
 * The cancellation guarantee lives in one place: cu_jobs_dowork marks a job delivered under the
 * lock, reading its state in the same critical section; cancel changes the state under the same
 * lock and refuses once delivered. Whatever the interleaving, a job is either cancelled before
 * that point (drop) or delivered (done), never both, never twice.
 */
#include "jobs/jobs.h"

#include <errno.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef __linux__
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>
#endif

#include "core/util.h"

#define TAG "JOBS"
#define PAGE_LEN 1024u
#define NPAGES (CU_JOBS_MAX_IN_FLIGHT / PAGE_LEN)
#define REUSE_RESERVE 256u /* freed slots kept before reuse starts */

typedef struct jslot {
    cu_job_desc d;
    atomic_int cancel;
    uint16_t gen;     /* 0: never used */
    uint8_t state;    /* cu_job_state */
    bool delivered;
    int worker;
    uint32_t heap_pos;
    uint64_t seq;
    cu_status status;
    cu_error err;
} jslot;

static struct {
    pthread_mutex_t mu;
    pthread_cond_t work_cv; /* a job was queued, or stopping */
    pthread_cond_t done_cv; /* a completion was posted */
    bool valid, stopping;
    pthread_t threads[CU_JOBS_MAX_THREADS];
    int nthreads;
    int nice; /* cu_jobs_desc.nice, set before the workers start */
    jslot *pages[NPAGES];
    uint32_t fresh; /* slots never used: fresh .. max */
    uint32_t *freeq, free_head, free_count; /* ring of released slot indices */
    uint32_t *heap, heap_n;                 /* pending slots, best first */
    uint32_t *doneq, done_head, done_count; /* ring of finished, undelivered slots */
    uint64_t seq;
    uint32_t session; /* setups so far; never reset */
    int outstanding;
    cu_jobs_stats stats;
} J = {.mu = PTHREAD_MUTEX_INITIALIZER, .work_cv = PTHREAD_COND_INITIALIZER};

static jslot *slot_at(uint32_t idx) { return &J.pages[idx / PAGE_LEN][idx % PAGE_LEN]; }
static uint32_t idx_of(cu_job j) { return j.id & 0xffffu; }
static cu_job handle_of(uint32_t idx) { return (cu_job){((uint32_t)slot_at(idx)->gen << 16) | idx}; }

const char *cu_job_state_name(cu_job_state s) {
    static const char *names[] = {"invalid", "pending", "running", "done", "failed", "cancelled"};
    return (unsigned)s <= CU_JOB_CANCELLED ? names[s] : "?";
}

/* Locked. The slot a live handle names, or NULL. */
static jslot *lookup(cu_job j) {
    if (!J.valid || j.id == 0) return NULL;
    uint32_t idx = idx_of(j);
    if (idx >= J.fresh) return NULL;
    jslot *s = slot_at(idx);
    return s->gen == (j.id >> 16) ? s : NULL;
}

/* ---- heap (locked) -------------------------------------------------------------------------- */

static bool before(uint32_t a, uint32_t b) {
    const jslot *x = slot_at(a), *y = slot_at(b);
    if (x->d.priority != y->d.priority) return x->d.priority > y->d.priority;
    return x->seq < y->seq;
}

static void heap_place(uint32_t pos, uint32_t idx) {
    J.heap[pos] = idx;
    slot_at(idx)->heap_pos = pos;
}

static void sift_up(uint32_t pos) {
    uint32_t idx = J.heap[pos];
    while (pos > 0) {
        uint32_t parent = (pos - 1) / 2;
        if (!before(idx, J.heap[parent])) break;
        heap_place(pos, J.heap[parent]);
        pos = parent;
    }
    heap_place(pos, idx);
}

static void sift_down(uint32_t pos) {
    uint32_t idx = J.heap[pos];
    for (;;) {
        uint32_t l = 2 * pos + 1, r = l + 1, best = pos;
        uint32_t best_idx = idx;
        if (l < J.heap_n && before(J.heap[l], best_idx)) best = l, best_idx = J.heap[l];
        if (r < J.heap_n && before(J.heap[r], best_idx)) best = r, best_idx = J.heap[r];
        if (best == pos) break;
        heap_place(pos, best_idx);
        pos = best;
    }
    heap_place(pos, idx);
}

static void heap_push(uint32_t idx) {
    J.heap[J.heap_n] = idx;
    slot_at(idx)->heap_pos = J.heap_n;
    J.heap_n++;
    sift_up(J.heap_n - 1);
}

static void heap_remove(uint32_t pos) {
    J.heap_n--;
    if (pos == J.heap_n) return;
    uint32_t moved = J.heap[J.heap_n]; /* the last entry fills the hole, then finds its place */
    heap_place(pos, moved);
    sift_down(pos);
    sift_up(slot_at(moved)->heap_pos);
}

/* ---- queues (locked) ------------------------------------------------------------------------ */

static void post_done(uint32_t idx) {
    J.doneq[(J.done_head + J.done_count) % CU_JOBS_MAX_IN_FLIGHT] = idx;
    J.done_count++;
    pthread_cond_broadcast(&J.done_cv);
}

static bool alloc_slot(uint32_t *out) {
    if (J.free_count > 0 && (J.free_count >= REUSE_RESERVE || J.fresh == CU_JOBS_MAX_IN_FLIGHT)) {
        *out = J.freeq[J.free_head];
        J.free_head = (J.free_head + 1) % CU_JOBS_MAX_IN_FLIGHT;
        J.free_count--;
        return true;
    }
    if (J.fresh == CU_JOBS_MAX_IN_FLIGHT) return false;
    uint32_t page = J.fresh / PAGE_LEN;
    if (!J.pages[page]) {
        J.pages[page] = calloc(PAGE_LEN, sizeof(jslot));
        if (!J.pages[page]) return false;
        /* Start each setup's generations elsewhere, so a handle kept across a shutdown and a
         * new setup is unlikely to name a new job (16 bits cannot make it impossible). */
        for (uint32_t k = 0; k < PAGE_LEN; k++) {
            atomic_init(&J.pages[page][k].cancel, 0);
            J.pages[page][k].gen = (uint16_t)(J.session * 4099u);
        }
    }
    *out = J.fresh++;
    return true;
}

static void release_slot(uint32_t idx) {
    J.freeq[(J.free_head + J.free_count) % CU_JOBS_MAX_IN_FLIGHT] = idx;
    J.free_count++;
}

/* Locked. Cancel one undelivered job; false if there was nothing (left) to cancel. */
static bool cancel_locked(uint32_t idx) {
    jslot *s = slot_at(idx);
    if (s->delivered) return false;
    switch (s->state) {
    case CU_JOB_PENDING:
        heap_remove(s->heap_pos);
        s->state = CU_JOB_CANCELLED;
        post_done(idx);
        return true;
    case CU_JOB_RUNNING:
        if (atomic_load(&s->cancel)) return false;
        atomic_store(&s->cancel, 1); /* the worker finishes it as CANCELLED */
        return true;
    case CU_JOB_DONE:
    case CU_JOB_FAILED:
        s->state = CU_JOB_CANCELLED; /* already in the completion queue: dowork drops it */
        J.stats.cancelled_running++;
        return true;
    default:
        return false;
    }
}

/* ---- workers -------------------------------------------------------------------------------- */

static void *worker_main(void *arg) {
    int worker = (int)(intptr_t)arg;
#ifdef __linux__
    /* per thread on Linux: only this worker (and threads it starts) drop in priority */
    if (J.nice > 0) {
        id_t tid = (id_t)syscall(SYS_gettid);
        errno = 0;
        int cur = getpriority(PRIO_PROCESS, tid);
        if (errno == 0 && setpriority(PRIO_PROCESS, tid, cur + J.nice > 19 ? 19 : cur + J.nice) != 0)
            CU_WARN(TAG, "worker %d: cannot lower its priority (%s)", worker, strerror(errno));
    }
#endif
    pthread_mutex_lock(&J.mu);
    for (;;) {
        while (!J.stopping && J.heap_n == 0) pthread_cond_wait(&J.work_cv, &J.mu);
        if (J.stopping) break;
        uint32_t idx = J.heap[0];
        heap_remove(0);
        jslot *s = slot_at(idx);
        s->state = CU_JOB_RUNNING;
        s->worker = worker;
        cu_job_ctx ctx = {.job = handle_of(idx), .worker = worker, .slot_ = s};
        cu_job_run_fn run = s->d.run;
        void *data = s->d.data;
        pthread_mutex_unlock(&J.mu);

        cu_error_clear(&ctx.err);
        cu_status st = run(&ctx, data);

        pthread_mutex_lock(&J.mu);
        s->status = st;
        if (st) {
            s->err = ctx.err;
            if (!s->err.status) s->err.status = st;
        }
        if (atomic_load(&s->cancel)) {
            s->state = CU_JOB_CANCELLED;
            J.stats.cancelled_running++;
        } else {
            s->state = st ? CU_JOB_FAILED : CU_JOB_DONE;
        }
        post_done(idx);
    }
    pthread_mutex_unlock(&J.mu);
    return NULL;
}

bool cu_job_cancelled(const cu_job_ctx *ctx) { return atomic_load(&((jslot *)ctx->slot_)->cancel) != 0; }

/* ---- setup / shutdown ----------------------------------------------------------------------- */

cu_jobs_desc cu_jobs_desc_defaults(const cu_jobs_desc *desc) {
    cu_jobs_desc d = desc ? *desc : (cu_jobs_desc){0};
    if (d.threads <= 0) d.threads = cu_cpu_count() - 1;
    if (d.threads < 1) d.threads = 1;
    if (d.threads > CU_JOBS_MAX_THREADS) d.threads = CU_JOBS_MAX_THREADS;
    if (d.nice == 0) d.nice = CU_JOBS_NICE;
    if (d.nice > 19) d.nice = 19;
    return d;
}

static void free_all(void) {
    for (uint32_t p = 0; p < NPAGES; p++) {
        free(J.pages[p]);
        J.pages[p] = NULL;
    }
    free(J.freeq);
    free(J.heap);
    free(J.doneq);
    J.freeq = J.heap = J.doneq = NULL;
}

cu_status cu_jobs_setup(const cu_jobs_desc *desc) {
    CU_CHECK(!J.valid, "cu_jobs_setup called twice");
    cu_jobs_desc d = cu_jobs_desc_defaults(desc);
    pthread_mutex_lock(&J.mu);
    J.fresh = J.free_head = J.free_count = J.heap_n = J.done_head = J.done_count = 0;
    J.seq = 0;
    J.outstanding = 0;
    memset(&J.stats, 0, sizeof J.stats);
    J.stopping = false;
    J.freeq = malloc(CU_JOBS_MAX_IN_FLIGHT * sizeof(uint32_t));
    J.heap = malloc(CU_JOBS_MAX_IN_FLIGHT * sizeof(uint32_t));
    J.doneq = malloc(CU_JOBS_MAX_IN_FLIGHT * sizeof(uint32_t));
    pthread_condattr_t ca;
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    int cv = pthread_cond_init(&J.done_cv, &ca);
    pthread_condattr_destroy(&ca);
    if (!J.freeq || !J.heap || !J.doneq || cv) {
        free_all();
        if (!cv) pthread_cond_destroy(&J.done_cv);
        pthread_mutex_unlock(&J.mu);
        CU_ERROR(TAG, "out of memory setting up the job system");
        return CU_EXIT_IO;
    }
    J.valid = true;
    J.session++;
    J.nthreads = 0;
    J.nice = d.nice;
    pthread_mutex_unlock(&J.mu);
    for (int i = 0; i < d.threads; i++) {
        int rc = pthread_create(&J.threads[i], NULL, worker_main, (void *)(intptr_t)i);
        if (rc) {
            CU_ERROR(TAG, "cannot start worker thread %d of %d: %s", i + 1, d.threads, strerror(rc));
            if (J.nthreads == 0) {
                cu_jobs_shutdown();
                return CU_EXIT_IO;
            }
            break; /* run with the threads we have */
        }
        J.nthreads++;
    }
    CU_DEBUG(TAG, "%d worker threads", J.nthreads);
    return 0;
}

void cu_jobs_shutdown(void) {
    pthread_mutex_lock(&J.mu);
    if (!J.valid) {
        pthread_mutex_unlock(&J.mu);
        return;
    }
    J.stopping = true;
    int dropped_pending = (int)J.heap_n;
    while (J.heap_n) {
        uint32_t idx = J.heap[0];
        heap_remove(0);
        slot_at(idx)->state = CU_JOB_CANCELLED;
        post_done(idx);
    }
    for (uint32_t i = 0; i < J.fresh; i++) {
        jslot *s = slot_at(i);
        if (!s->delivered && s->state == CU_JOB_RUNNING) atomic_store(&s->cancel, 1);
    }
    pthread_cond_broadcast(&J.work_cv);
    pthread_mutex_unlock(&J.mu);
    for (int i = 0; i < J.nthreads; i++) pthread_join(J.threads[i], NULL);
    J.nthreads = 0;
    /* Workers are gone: everything undelivered is in the completion queue. Drop it all. */
    int dropped = 0;
    for (;;) {
        pthread_mutex_lock(&J.mu);
        if (!J.done_count) {
            pthread_mutex_unlock(&J.mu);
            break;
        }
        uint32_t idx = J.doneq[J.done_head];
        J.done_head = (J.done_head + 1) % CU_JOBS_MAX_IN_FLIGHT;
        J.done_count--;
        jslot *s = slot_at(idx);
        s->delivered = true;
        s->state = CU_JOB_CANCELLED;
        J.outstanding--;
        J.stats.dropped++;
        cu_job h = handle_of(idx);
        cu_job_desc d = s->d;
        pthread_mutex_unlock(&J.mu);
        if (d.drop) d.drop(h, d.data);
        dropped++;
    }
    pthread_mutex_lock(&J.mu);
    free_all();
    pthread_cond_destroy(&J.done_cv);
    J.valid = false;
    J.stopping = false;
    pthread_mutex_unlock(&J.mu);
    CU_DEBUG(TAG, "shut down: %d pending jobs dropped, %d undelivered in all", dropped_pending, dropped);
}

bool cu_jobs_valid(void) {
    pthread_mutex_lock(&J.mu);
    bool v = J.valid && !J.stopping;
    pthread_mutex_unlock(&J.mu);
    return v;
}

int cu_jobs_threads(void) {
    pthread_mutex_lock(&J.mu);
    int n = J.valid ? J.nthreads : 0;
    pthread_mutex_unlock(&J.mu);
    return n;
}

/* ---- submit / cancel / state ---------------------------------------------------------------- */

cu_job cu_jobs_submit(const cu_job_desc *desc) {
    CU_CHECK(desc && desc->run, "a job needs a run function");
    pthread_mutex_lock(&J.mu);
    if (!J.valid || J.stopping) {
        pthread_mutex_unlock(&J.mu);
        CU_WARN(TAG, "job '%s' refused: the job system is not running", desc->name ? desc->name : "?");
        return (cu_job){0};
    }
    uint32_t idx;
    if (!alloc_slot(&idx)) {
        pthread_mutex_unlock(&J.mu);
        CU_ERROR(TAG, "job '%s' refused: %d jobs in flight (or out of memory)", desc->name ? desc->name : "?", CU_JOBS_MAX_IN_FLIGHT);
        return (cu_job){0};
    }
    jslot *s = slot_at(idx);
    s->d = *desc;
    s->gen = (uint16_t)(s->gen + 1);
    if (s->gen == 0) s->gen = 1; /* keeps handles nonzero */
    s->state = CU_JOB_PENDING;
    s->delivered = false;
    s->worker = -1;
    s->status = 0;
    s->err.status = 0;
    s->err.msg[0] = 0;
    s->seq = J.seq++;
    atomic_store(&s->cancel, 0);
    heap_push(idx);
    J.outstanding++;
    J.stats.submitted++;
    cu_job h = handle_of(idx);
    pthread_cond_signal(&J.work_cv);
    pthread_mutex_unlock(&J.mu);
    return h;
}

bool cu_jobs_cancel(cu_job job) {
    pthread_mutex_lock(&J.mu);
    jslot *s = lookup(job);
    bool ok = s && cancel_locked(idx_of(job));
    pthread_mutex_unlock(&J.mu);
    return ok;
}

int cu_jobs_cancel_key(uint64_t key) {
    if (key == 0) return 0;
    int n = 0;
    pthread_mutex_lock(&J.mu);
    if (J.valid)
        for (uint32_t i = 0; i < J.fresh; i++) {
            jslot *s = slot_at(i);
            if (s->gen && s->d.key == key && cancel_locked(i)) n++;
        }
    pthread_mutex_unlock(&J.mu);
    return n;
}

cu_job_state cu_jobs_state(cu_job job) {
    pthread_mutex_lock(&J.mu);
    jslot *s = lookup(job);
    cu_job_state st = s ? (cu_job_state)s->state : CU_JOB_INVALID;
    pthread_mutex_unlock(&J.mu);
    return st;
}

/* ---- delivery ------------------------------------------------------------------------------- */

int cu_jobs_dowork(int max_items, double budget_s) {
    double t0 = budget_s > 0 ? cu_wall_seconds() : 0;
    int n = 0;
    pthread_mutex_lock(&J.mu);
    while (J.valid && J.done_count) {
        if (max_items > 0 && n >= max_items) break;
        if (budget_s > 0 && n > 0 && cu_wall_seconds() - t0 >= budget_s) break;
        uint32_t idx = J.doneq[J.done_head];
        J.done_head = (J.done_head + 1) % CU_JOBS_MAX_IN_FLIGHT;
        J.done_count--;
        jslot *s = slot_at(idx);
        s->delivered = true; /* from here on, cancel refuses: the state read below is final */
        cu_job_state st = (cu_job_state)s->state;
        cu_job h = handle_of(idx);
        cu_job_desc d = s->d;
        cu_error err = s->err;
        J.outstanding--;
        if (st == CU_JOB_CANCELLED) J.stats.dropped++;
        else J.stats.delivered++, J.stats.failed += st == CU_JOB_FAILED;
        pthread_mutex_unlock(&J.mu);
        if (st == CU_JOB_CANCELLED) {
            if (d.drop) d.drop(h, d.data);
        } else if (d.done) {
            d.done(h, st, d.data, &err);
        }
        n++;
        pthread_mutex_lock(&J.mu);
        if (J.valid) release_slot(idx); /* unless a callback shut the system down */
    }
    pthread_mutex_unlock(&J.mu);
    return n;
}

bool cu_jobs_flush(double timeout_s) {
    double end = cu_wall_seconds() + timeout_s;
    for (;;) {
        cu_jobs_dowork(0, 0);
        pthread_mutex_lock(&J.mu);
        if (!J.valid || J.outstanding == 0) {
            pthread_mutex_unlock(&J.mu);
            return true;
        }
        double left = end - cu_wall_seconds();
        if (left <= 0) {
            pthread_mutex_unlock(&J.mu);
            return false;
        }
        if (J.done_count == 0) {
            struct timespec ts;
            clock_gettime(CLOCK_MONOTONIC, &ts);
            double wait = left < 0.05 ? left : 0.05;
            long ns = ts.tv_nsec + (long)(wait * 1e9);
            ts.tv_sec += ns / 1000000000L;
            ts.tv_nsec = ns % 1000000000L;
            int rc = pthread_cond_timedwait(&J.done_cv, &J.mu, &ts);
            (void)rc; /* ETIMEDOUT or woken: either way, loop */
        }
        pthread_mutex_unlock(&J.mu);
    }
}

int cu_jobs_outstanding(void) {
    pthread_mutex_lock(&J.mu);
    int n = J.valid ? J.outstanding : 0;
    pthread_mutex_unlock(&J.mu);
    return n;
}

cu_jobs_stats cu_jobs_get_stats(void) {
    pthread_mutex_lock(&J.mu);
    cu_jobs_stats s = J.stats;
    pthread_mutex_unlock(&J.mu);
    return s;
}
