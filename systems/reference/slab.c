/* slab.c — the homogeneous-slab mode of the reference renderer (physical validation, docs/reference.md).
 *
 * A plane-parallel slab 0 <= z <= τ in optical units (σt = 1), index-matched, lit at normal
 * incidence: the classic problem of van de Hulst's "Multiple Light Scattering" tables. Photons are
 * traced forward with analog free paths and the same phase sampler as the path tracer
 * (cu_phase_sample), so the tables check the sampling and the transport loop independently of the
 * grid machinery. Absorption is implicit (the weight takes ω at each collision and the lost part is
 * scored as absorbed); Russian roulette below weight 1/4 keeps every score in [0, 1]. R, T and A
 * are unbiased and R + T + A = 1 in expectation (exactly per photon when ω = 1).
 * Photons go in batches of 4096 with one stream per batch and the batches are summed in index
 * order, so the result does not depend on the thread count.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_light/phase.h"
#include "core/util.h"
#include "reference/reference.h"

#define SLAB_BATCH 4096

typedef struct slab_ctx {
    double tau, albedo;
    cu_phase phase;
    long long n;
    uint64_t seed;
    double *acc; /* per batch: R, R², T, T², A, A² */
} slab_ctx;

static void slab_batch(void *vctx, int batch, int thread) {
    (void)thread;
    slab_ctx *c = vctx;
    long long first = (long long)batch * SLAB_BATCH;
    long long count = c->n - first < SLAB_BATCH ? c->n - first : SLAB_BATCH;
    cu_rng rng = cu_rng_seed(cu_hash3(c->seed, (uint64_t)batch, 0x51ABu), (uint64_t)batch);
    double s[6] = {0};
    for (long long i = 0; i < count; i++) {
        double z = 0, w = 1, r = 0, t = 0, a = 0;
        cu_v3 d = cu_v3_make(0, 0, 1);
        for (;;) {
            double len = -log(1.0 - cu_rng_f64(&rng));
            z += d.z * len;
            if (z >= c->tau) {
                t = w;
                break;
            }
            if (z <= 0) {
                r = w;
                break;
            }
            a += w * (1.0 - c->albedo);
            w *= c->albedo;
            if (w <= 0) break;
            if (w < 0.25) {
                double q = w / 0.25;
                if (cu_rng_f64(&rng) >= q) break;
                w = 0.25;
            }
            d = cu_phase_sample(&c->phase, d, &rng);
        }
        s[0] += r;
        s[1] += r * r;
        s[2] += t;
        s[3] += t * t;
        s[4] += a;
        s[5] += a * a;
    }
    memcpy(c->acc + (size_t)batch * 6, s, sizeof s);
}

static double mean_se(double sum, double sum2, long long n, double *se) {
    double m = sum / (double)n;
    double var = n > 1 ? (sum2 - (double)n * m * m) / (double)(n - 1) : 0;
    *se = var > 0 ? sqrt(var / (double)n) : 0;
    return m;
}

cu_status cu_slab_run(const cu_slab_desc *d, cu_slab_result *r, cu_error *err) {
    memset(r, 0, sizeof *r);
    if (!(d->tau > 0 && d->tau <= 1e4)) {
        cu_error_set(err, CU_EXIT_INPUT, "slab: --tau: %g must lie in (0, 10000]", d->tau);
        return CU_EXIT_INPUT;
    }
    if (!(d->albedo >= 0 && d->albedo <= 1)) {
        cu_error_set(err, CU_EXIT_INPUT, "slab: --albedo: %g must lie in [0, 1]", d->albedo);
        return CU_EXIT_INPUT;
    }
    long long n = d->samples ? d->samples : 1000000;
    if (n < 2 || n > (long long)SLAB_BATCH * 1000000000LL / 1000) {
        cu_error_set(err, CU_EXIT_INPUT, "slab: --samples: %lld must lie in [2, 4.096e9]", n);
        return CU_EXIT_INPUT;
    }
    slab_ctx c;
    memset(&c, 0, sizeof c);
    cu_status st = cu_phase_init(&c.phase, &(cu_phase_desc){d->phase.model, d->phase.g, 0}, err);
    if (st) return st;
    c.tau = d->tau;
    c.albedo = d->albedo;
    c.n = n;
    c.seed = d->seed;
    long long nb = (n + SLAB_BATCH - 1) / SLAB_BATCH;
    c.acc = calloc((size_t)nb * 6, sizeof(double));
    if (!c.acc) {
        cu_phase_fini(&c.phase);
        cu_error_set(err, CU_EXIT_IO, "slab: out of memory");
        return CU_EXIT_IO;
    }
    double t0 = cu_wall_seconds();
    cu_parallel_for((int)nb, d->threads, slab_batch, &c);
    double s[6] = {0};
    for (long long b = 0; b < nb; b++)
        for (int k = 0; k < 6; k++) s[k] += c.acc[b * 6 + k];
    r->R = mean_se(s[0], s[1], n, &r->R_se);
    r->T = mean_se(s[2], s[3], n, &r->T_se);
    r->A = mean_se(s[4], s[5], n, &r->A_se);
    r->T_direct = exp(-d->tau);
    r->samples = n;
    r->seconds = cu_wall_seconds() - t0;
    free(c.acc);
    cu_phase_fini(&c.phase);
    return 0;
}
