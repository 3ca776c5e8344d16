/* test_jobs.c — the job system (engine/jobs): 10^4 jobs with random cancellation (each job ends
 * in exactly one callback; no cancelled result is ever delivered), priority order with one
 * worker, cancelling a running job, early stop through the cancel flag, failures, bounded
 * delivery, shutdown with pending work, handle reuse. Runs under ThreadSanitizer (`make tsan`).
 * Each test sets up and shuts down its own job system. */
#include "tests/test.h"

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/rng.h"
#include "core/util.h"
#include "jobs/jobs.h"

static void nap_us(long us) {
    struct timespec ts = {us / 1000000, (us % 1000000) * 1000};
    nanosleep(&ts, NULL);
}

/* Spin (with naps) until the job reaches `want`, at most ~5 s. */
static bool wait_state(cu_job j, cu_job_state want) {
    for (int k = 0; k < 50000; k++) {
        if (cu_jobs_state(j) == want) return true;
        nap_us(100);
    }
    return false;
}

/* ---- 10^4 jobs, random cancellation -------------------------------------------------------- */

enum { NJOBS = 10000, NKEYS = 97 };

typedef struct rjob {
    int id;
    uint64_t key;
    int result;       /* written by run() */
    unsigned acc;
    int done, dropped; /* main thread only */
    bool expect_drop;  /* a cancel that returned true (or a covering cancel_key) came before delivery */
    cu_job h;
} rjob;

static rjob g_r[NJOBS];
static int g_done_wrong;

static cu_status rjob_run(cu_job_ctx *ctx, void *data) {
    rjob *r = data;
    unsigned acc = (unsigned)r->id;
    for (int k = 0; k < 200 + (r->id % 7) * 300; k++) {
        acc = acc * 1664525u + 1013904223u;
        if ((k & 63) == 0 && cu_job_cancelled(ctx)) return 0; /* stop early: result irrelevant */
    }
    r->acc = acc; /* keeps the loop from being optimised away */
    r->result = r->id * 3;
    return 0;
}

static void rjob_done(cu_job job, cu_job_state st, void *data, const cu_error *err) {
    (void)err;
    rjob *r = data;
    r->done++;
    if (job.id != r->h.id || st != CU_JOB_DONE || r->result != r->id * 3) g_done_wrong++;
}

static void rjob_drop(cu_job job, void *data) {
    rjob *r = data;
    (void)job;
    r->dropped++;
}

TEST(jobs, random_cancellation_10k) {
    CHECK_EQ_INT(cu_jobs_setup(&(cu_jobs_desc){.threads = 3}), 0);
    CHECK_EQ_INT(cu_jobs_threads(), 3);
    cu_rng rng = cu_rng_seed(2002, 7);
    g_done_wrong = 0;
    int key_cancel_mismatch = 0, bad_false = 0, bad_true = 0;
    for (int i = 0; i < NJOBS; i++) {
        rjob *r = &g_r[i];
        memset(r, 0, sizeof *r);
        r->id = i;
        r->key = (uint64_t)(cu_rng_u32(&rng) % NKEYS) + 1;
        r->h = cu_jobs_submit(&(cu_job_desc){.run = rjob_run, .done = rjob_done, .drop = rjob_drop, .data = r,
                                             .priority = (int)(cu_rng_u32(&rng) % 5), .key = r->key, .name = "rjob"});
        CHECK(r->h.id != 0);
        uint32_t dice = cu_rng_u32(&rng) % 100;
        if (dice < 20) {
            /* Cancel an earlier job by handle: mostly a recent one (likely still pending or
             * running), sometimes any (likely delivered already: the cancel must be refused). */
            uint32_t back = dice < 15 ? cu_rng_u32(&rng) % 32u : cu_rng_u32(&rng) % (uint32_t)(i + 1);
            rjob *c = &g_r[back > (uint32_t)i ? 0 : i - (int)back];
            bool undelivered = c->done + c->dropped == 0;
            bool ok = cu_jobs_cancel(c->h);
            if (ok) {
                if (!undelivered || c->expect_drop) bad_true++; /* cancelled twice or after delivery */
                c->expect_drop = true;
            } else if (undelivered && !c->expect_drop) {
                bad_false++; /* refused although nothing had been delivered or cancelled */
            }
        } else if (dice < 22) {
            /* Cancel a whole key: every undelivered, not yet cancelled job with it. */
            uint64_t key = (uint64_t)(cu_rng_u32(&rng) % NKEYS) + 1;
            int expect = 0;
            for (int k = 0; k <= i; k++)
                if (g_r[k].key == key && g_r[k].done + g_r[k].dropped == 0 && !g_r[k].expect_drop) {
                    g_r[k].expect_drop = true;
                    expect++;
                }
            int got = cu_jobs_cancel_key(key);
            if (got != expect) key_cancel_mismatch++;
        }
        if (dice >= 90) cu_jobs_dowork(0, 0); /* deliveries interleaved with submission */
    }
    CHECK(cu_jobs_flush(60.0));
    CHECK_EQ_INT(cu_jobs_outstanding(), 0);
    int twice = 0, never = 0, cancelled_delivered = 0, lost = 0, dropped = 0, done = 0;
    for (int i = 0; i < NJOBS; i++) {
        rjob *r = &g_r[i];
        twice += r->done + r->dropped > 1;
        never += r->done + r->dropped == 0;
        cancelled_delivered += r->expect_drop && r->done;
        lost += !r->expect_drop && !r->done;
        dropped += r->dropped;
        done += r->done;
        if (cu_jobs_state(r->h) != (r->expect_drop ? CU_JOB_CANCELLED : CU_JOB_DONE) && cu_jobs_state(r->h) != CU_JOB_INVALID) lost++;
    }
    CHECK_EQ_INT(twice, 0);
    CHECK_EQ_INT(never, 0);
    CHECK_EQ_INT(cancelled_delivered, 0);
    CHECK_EQ_INT(lost, 0);
    CHECK_EQ_INT(g_done_wrong, 0);
    CHECK_EQ_INT(bad_true, 0);
    CHECK_EQ_INT(bad_false, 0);
    CHECK_EQ_INT(key_cancel_mismatch, 0);
    CHECK(dropped > 300 && done > 1000); /* the dice did cancel a share (timing decides how many) */
    cu_jobs_stats st = cu_jobs_get_stats();
    CHECK_EQ_INT(st.submitted, NJOBS);
    CHECK_EQ_INT(st.delivered, done);
    CHECK_EQ_INT(st.dropped, dropped);
    printf("  10^4 jobs: %d delivered, %d dropped (%llu cancelled while running or finished)\n", done, dropped,
           (unsigned long long)st.cancelled_running);
    cu_jobs_shutdown();
}

/* ---- priority order with one worker ------------------------------------------------------- */

static atomic_int g_gate;
static int g_order[4096], g_norder; /* written by the single worker, read after flush */

static cu_status gate_run(cu_job_ctx *ctx, void *data) {
    (void)data;
    while (!atomic_load(&g_gate) && !cu_job_cancelled(ctx)) nap_us(200);
    return 0;
}

static cu_status order_run(cu_job_ctx *ctx, void *data) {
    (void)ctx;
    g_order[g_norder++] = (int)(intptr_t)data;
    return 0;
}

TEST(jobs, priority_order_one_worker) {
    CHECK_EQ_INT(cu_jobs_setup(&(cu_jobs_desc){.threads = 1}), 0);
    atomic_store(&g_gate, 0);
    g_norder = 0;
    cu_job gate = cu_jobs_submit(&(cu_job_desc){.run = gate_run, .name = "gate"});
    CHECK(wait_state(gate, CU_JOB_RUNNING)); /* the worker is busy: the rest queue up */
    /* Job i has priority prio[i]; expected: higher first, submission order among equals. */
    static const int prio[] = {1, 5, 3, 5, -2, 3, 0, 5, 1, 9, 3, -2};
    enum { N = sizeof prio / sizeof prio[0] };
    cu_job hs[N];
    for (int i = 0; i < N; i++) hs[i] = cu_jobs_submit(&(cu_job_desc){.run = order_run, .data = (void *)(intptr_t)i, .priority = prio[i]});
    CHECK_EQ_INT(cu_jobs_state(hs[0]), CU_JOB_PENDING);
    /* Cancel one pending job in the middle of the heap: the order of the rest is kept. */
    CHECK(cu_jobs_cancel(hs[5]));
    CHECK(!cu_jobs_cancel(hs[5]));
    atomic_store(&g_gate, 1);
    CHECK(cu_jobs_flush(10.0));
    static const int want[] = {9, 1, 3, 7, 2, 10, 0, 8, 6, 4, 11};
    CHECK_EQ_INT(g_norder, 11);
    for (int i = 0; i < 11 && i < g_norder; i++) CHECK_MSG(g_order[i] == want[i], "position %d: job %d, want %d", i, g_order[i], want[i]);
    CHECK_EQ_INT(cu_jobs_state(hs[9]), CU_JOB_DONE);
    CHECK_EQ_INT(cu_jobs_state(hs[5]), CU_JOB_CANCELLED);

    /* Randomised: 3000 jobs, priorities in [0, 40), 600 cancelled while pending (removals from
     * anywhere in the heap); the rest must run sorted by (priority desc, submission asc). */
    enum { M = 3000 };
    static int mprio[M];
    static cu_job mh[M];
    static bool mcancel[M];
    cu_rng rng = cu_rng_seed(7, 2002);
    atomic_store(&g_gate, 0);
    g_norder = 0;
    gate = cu_jobs_submit(&(cu_job_desc){.run = gate_run, .name = "gate"});
    CHECK(wait_state(gate, CU_JOB_RUNNING));
    for (int i = 0; i < M; i++) {
        mprio[i] = (int)(cu_rng_u32(&rng) % 40);
        mcancel[i] = false;
        mh[i] = cu_jobs_submit(&(cu_job_desc){.run = order_run, .data = (void *)(intptr_t)i, .priority = mprio[i]});
    }
    for (int k = 0; k < 600; k++) {
        int i = (int)(cu_rng_u32(&rng) % M);
        CHECK(cu_jobs_cancel(mh[i]) == !mcancel[i]);
        mcancel[i] = true;
    }
    int expect_n = 0;
    for (int i = 0; i < M; i++) expect_n += !mcancel[i];
    atomic_store(&g_gate, 1);
    CHECK(cu_jobs_flush(20.0));
    CHECK_EQ_INT(g_norder, expect_n);
    int misordered = 0, ran_cancelled = 0;
    for (int k = 0; k < g_norder; k++) {
        ran_cancelled += mcancel[g_order[k]];
        if (k > 0) {
            int a = g_order[k - 1], b = g_order[k];
            misordered += !(mprio[a] > mprio[b] || (mprio[a] == mprio[b] && a < b));
        }
    }
    CHECK_EQ_INT(misordered, 0);
    CHECK_EQ_INT(ran_cancelled, 0);
    cu_jobs_shutdown();
}

/* ---- cancelling running and finished jobs ------------------------------------------------- */

typedef struct cjob { atomic_int started, stopped_early; int done, dropped; } cjob;

static cu_status spin_run(cu_job_ctx *ctx, void *data) {
    cjob *c = data;
    atomic_store(&c->started, 1);
    while (!atomic_load(&g_gate)) {
        if (cu_job_cancelled(ctx)) {
            atomic_store(&c->stopped_early, 1);
            return 0;
        }
        nap_us(200);
    }
    return 0;
}

static cu_status ignore_cancel_run(cu_job_ctx *ctx, void *data) {
    (void)ctx;
    cjob *c = data;
    atomic_store(&c->started, 1);
    while (!atomic_load(&g_gate)) nap_us(200); /* never polls: finishes after the cancel */
    return 0;
}

static void cjob_done(cu_job j, cu_job_state st, void *data, const cu_error *err) {
    (void)j, (void)st, (void)err;
    ((cjob *)data)->done++;
}
static void cjob_drop(cu_job j, void *data) {
    (void)j;
    ((cjob *)data)->dropped++;
}

TEST(jobs, cancel_running_and_finished) {
    CHECK_EQ_INT(cu_jobs_setup(&(cu_jobs_desc){.threads = 2}), 0);
    atomic_store(&g_gate, 0);
    cjob a = {0}, b = {0}, c = {0};
    cu_job ja = cu_jobs_submit(&(cu_job_desc){.run = spin_run, .done = cjob_done, .drop = cjob_drop, .data = &a});
    cu_job jb = cu_jobs_submit(&(cu_job_desc){.run = ignore_cancel_run, .done = cjob_done, .drop = cjob_drop, .data = &b});
    CHECK(wait_state(ja, CU_JOB_RUNNING));
    CHECK(wait_state(jb, CU_JOB_RUNNING));
    CHECK(cu_jobs_cancel(ja)); /* polls the flag: stops early */
    CHECK(cu_jobs_cancel(jb)); /* does not poll: runs to the end, result dropped */
    CHECK(!cu_jobs_cancel(jb));
    CHECK_EQ_INT(cu_jobs_state(jb), CU_JOB_RUNNING);
    CHECK(wait_state(ja, CU_JOB_CANCELLED));
    CHECK_EQ_INT(atomic_load(&a.stopped_early), 1);
    atomic_store(&g_gate, 1);
    CHECK(wait_state(jb, CU_JOB_CANCELLED));
    /* A job that finished but was not delivered yet: a cancel still wins. */
    cu_job jc = cu_jobs_submit(&(cu_job_desc){.run = spin_run, .done = cjob_done, .drop = cjob_drop, .data = &c});
    CHECK(wait_state(jc, CU_JOB_DONE));
    CHECK(cu_jobs_cancel(jc));
    CHECK(cu_jobs_flush(10.0));
    CHECK_EQ_INT(a.done + b.done + c.done, 0);
    CHECK_EQ_INT(a.dropped + b.dropped + c.dropped, 3);
    /* After delivery a cancel is refused. */
    cjob d = {0};
    cu_job jd = cu_jobs_submit(&(cu_job_desc){.run = spin_run, .done = cjob_done, .drop = cjob_drop, .data = &d});
    CHECK(cu_jobs_flush(10.0));
    CHECK_EQ_INT(d.done, 1);
    CHECK(!cu_jobs_cancel(jd));
    CHECK_EQ_INT(cu_jobs_state(jd), CU_JOB_DONE);
    CHECK(!cu_jobs_cancel((cu_job){0}));
    CHECK_EQ_INT(cu_jobs_state((cu_job){0}), CU_JOB_INVALID);
    cu_jobs_shutdown();
}

/* ---- failures and bounded delivery --------------------------------------------------------- */

static cu_status fail_run(cu_job_ctx *ctx, void *data) {
    cu_error_set(&ctx->err, CU_EXIT_IO, "view %d: disk full", (int)(intptr_t)data);
    return CU_EXIT_IO;
}
static cu_status quick_run(cu_job_ctx *ctx, void *data) {
    (void)ctx, (void)data;
    return 0;
}
static char g_fail_msg[600];
static int g_fail_state, g_quick_done;
static void fail_done(cu_job j, cu_job_state st, void *data, const cu_error *err) {
    (void)j, (void)data;
    g_fail_state = st;
    snprintf(g_fail_msg, sizeof g_fail_msg, "%d %s", err->status, err->msg);
}
static void quick_done(cu_job j, cu_job_state st, void *data, const cu_error *err) {
    (void)j, (void)st, (void)data, (void)err;
    g_quick_done++;
}

TEST(jobs, failure_and_bounded_dowork) {
    CHECK_EQ_INT(cu_jobs_setup(NULL), 0);
    cu_jobs_desc d = cu_jobs_desc_defaults(NULL);
    CHECK(d.threads >= 1 && d.threads == (cu_cpu_count() > 1 ? cu_cpu_count() - 1 : 1));
    cu_job f = cu_jobs_submit(&(cu_job_desc){.run = fail_run, .done = fail_done, .data = (void *)(intptr_t)17});
    CHECK(cu_jobs_flush(10.0));
    CHECK_EQ_INT(g_fail_state, CU_JOB_FAILED);
    CHECK_STR(g_fail_msg, "3 view 17: disk full");
    CHECK_EQ_INT(cu_jobs_state(f), CU_JOB_FAILED);
    CHECK_EQ_INT(cu_jobs_get_stats().failed, 1);
    g_quick_done = 0;
    cu_job hs[50];
    for (int i = 0; i < 50; i++) hs[i] = cu_jobs_submit(&(cu_job_desc){.run = quick_run, .done = quick_done});
    /* Wait for every job to finish without delivering any. */
    for (int i = 0; i < 50; i++) CHECK(wait_state(hs[i], CU_JOB_DONE));
    CHECK_EQ_INT(cu_jobs_outstanding(), 50);
    CHECK_EQ_INT(g_quick_done, 0); /* nothing is delivered behind the main thread's back */
    CHECK_EQ_INT(cu_jobs_dowork(10, 0), 10);
    CHECK_EQ_INT(g_quick_done, 10);
    CHECK(cu_jobs_flush(10.0));
    CHECK_EQ_INT(g_quick_done, 50);
    CHECK_EQ_INT(cu_jobs_dowork(0, 0), 0);
    cu_jobs_shutdown();
}

/* ---- shutdown with pending work ----------------------------------------------------------- */

TEST(jobs, shutdown_with_pending_work) {
    CHECK_EQ_INT(cu_jobs_setup(&(cu_jobs_desc){.threads = 1}), 0);
    atomic_store(&g_gate, 0); /* never opened: the running job must see the cancel flag */
    cjob blocker = {0};
    cu_job jb = cu_jobs_submit(&(cu_job_desc){.run = spin_run, .done = cjob_done, .drop = cjob_drop, .data = &blocker});
    CHECK(wait_state(jb, CU_JOB_RUNNING));
    enum { N = 100 };
    static cjob pend[N];
    for (int i = 0; i < N; i++) {
        memset(&pend[i], 0, sizeof pend[i]);
        cu_jobs_submit(&(cu_job_desc){.run = spin_run, .done = cjob_done, .drop = cjob_drop, .data = &pend[i], .priority = i});
    }
    CHECK_EQ_INT(cu_jobs_outstanding(), N + 1);
    cu_jobs_shutdown(); /* returns: the blocker stopped on its flag, workers joined */
    CHECK(!cu_jobs_valid());
    int started = 0, dropped = 0, done = 0;
    for (int i = 0; i < N; i++) started += atomic_load(&pend[i].started), dropped += pend[i].dropped, done += pend[i].done;
    CHECK_EQ_INT(started, 0);
    CHECK_EQ_INT(dropped, N);
    CHECK_EQ_INT(done, 0);
    CHECK_EQ_INT(blocker.dropped, 1);
    CHECK_EQ_INT(atomic_load(&blocker.stopped_early), 1);
    cu_test_capture_begin();
    CHECK(cu_jobs_submit(&(cu_job_desc){.run = quick_run}).id == 0);
    cu_test_capture_end();
    CHECK(strstr(cu_test_capture_text(), "JOBS: job '?' refused: the job system is not running") != NULL);
    cu_jobs_shutdown(); /* twice is harmless */
    CHECK_EQ_INT(cu_jobs_dowork(0, 0), 0);
}

/* ---- handles ------------------------------------------------------------------------------ */

TEST(jobs, handle_reuse_never_matches) {
    CHECK_EQ_INT(cu_jobs_setup(&(cu_jobs_desc){.threads = 1}), 0);
    cu_job first = cu_jobs_submit(&(cu_job_desc){.run = quick_run});
    CHECK(cu_jobs_flush(10.0));
    CHECK_EQ_INT(cu_jobs_state(first), CU_JOB_DONE); /* final state answered after delivery */
    int clash = 0;
    for (int i = 0; i < 600; i++) {
        cu_job j = cu_jobs_submit(&(cu_job_desc){.run = quick_run});
        clash += j.id == first.id;
        if (i % 50 == 0) cu_jobs_flush(10.0);
    }
    CHECK(cu_jobs_flush(10.0));
    CHECK_EQ_INT(clash, 0);
    CHECK_EQ_INT(cu_jobs_state(first), CU_JOB_INVALID); /* its slot was reused under a new generation */
    cu_jobs_shutdown();
}

/* ---- submitting from workers and from callbacks ------------------------------------------- */

static atomic_int g_child_runs;
static int g_chain_done; /* main thread only */

static cu_status child_run(cu_job_ctx *ctx, void *data) {
    (void)ctx, (void)data;
    atomic_fetch_add(&g_child_runs, 1);
    return 0;
}
static void chain_done(cu_job j, cu_job_state st, void *data, const cu_error *err) {
    (void)j, (void)st, (void)err;
    g_chain_done++;
    intptr_t depth = (intptr_t)data;
    if (depth < 5) /* a completion that queues the next step, as a progressive bake would */
        CHECK(cu_jobs_submit(&(cu_job_desc){.run = child_run, .done = chain_done, .data = (void *)(depth + 1)}).id != 0);
}
static cu_status parent_run(cu_job_ctx *ctx, void *data) {
    (void)ctx, (void)data;
    for (int i = 0; i < 20; i++) /* split work from inside a worker */
        if (cu_jobs_submit(&(cu_job_desc){.run = child_run, .name = "child"}).id == 0) return CU_EXIT_IO;
    return 0;
}

TEST(jobs, submit_from_run_and_done) {
    CHECK_EQ_INT(cu_jobs_setup(&(cu_jobs_desc){.threads = 2}), 0);
    atomic_store(&g_child_runs, 0);
    g_chain_done = 0;
    cu_job p = cu_jobs_submit(&(cu_job_desc){.run = parent_run});
    cu_jobs_submit(&(cu_job_desc){.run = child_run, .done = chain_done, .data = (void *)(intptr_t)0});
    CHECK(cu_jobs_flush(10.0));
    CHECK_EQ_INT(cu_jobs_state(p), CU_JOB_DONE);
    CHECK_EQ_INT(g_chain_done, 6);
    CHECK_EQ_INT(atomic_load(&g_child_runs), 20 + 6);
    CHECK_EQ_INT(cu_jobs_outstanding(), 0);
    cu_jobs_shutdown();
}

/* ---- workers run below the caller's priority (Linux) ------------------------------------- */

#ifdef __linux__
#include <errno.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

static atomic_int g_worker_nice;
static cu_status nice_run(cu_job_ctx *ctx, void *data) {
    (void)ctx, (void)data;
    errno = 0;
    int p = getpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid));
    atomic_store(&g_worker_nice, errno ? 1000 : p);
    return 0;
}

static int worker_nice(int nice) {
    atomic_store(&g_worker_nice, -1000);
    if (cu_jobs_setup(&(cu_jobs_desc){.threads = 1, .nice = nice})) return -2000;
    cu_jobs_submit(&(cu_job_desc){.run = nice_run});
    bool ok = cu_jobs_flush(10.0);
    cu_jobs_shutdown();
    return ok ? atomic_load(&g_worker_nice) : -3000;
}

TEST(jobs, workers_yield_to_the_caller) {
    errno = 0;
    int caller = getpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid));
    CHECK_EQ_INT(errno, 0);
    int want = caller + CU_JOBS_NICE > 19 ? 19 : caller + CU_JOBS_NICE;
    CHECK_EQ_INT(worker_nice(0), want);  /* the default: CU_JOBS_NICE steps lower */
    CHECK_EQ_INT(worker_nice(3), caller + 3 > 19 ? 19 : caller + 3);
    CHECK_EQ_INT(worker_nice(-1), caller); /* < 0: the caller's own priority */
    errno = 0;
    CHECK_EQ_INT(getpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid)), caller); /* the caller is untouched */
}
#endif
