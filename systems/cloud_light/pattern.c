/* pattern.c — the reference pattern of multiple scattering (paper §5.2, docs/contract.md §3.4).
 *
 * Why Monte Carlo, and why this kind: the paper's pattern is "the fraction of light a voxel gets
 * from each neighbour through further scatterings". Order 2 alone has a closed form for distant
 * voxels, but the source voxel itself and its touching neighbours are singular in a point-to-point
 * formula, and orders 3+ would need isotropic re-emission to stay closed-form, which is poor for a
 * forward-peaked phase (g = 0.85). A photon simulation in the homogeneous representative medium
 * handles all of it with the real phase function, and conserves energy by construction.
 *
 * Noise: every flight is tallied by its expected value — the exact probability e^(−σ̄t0) − e^(−σ̄t1)
 * of colliding inside each cell the straight flight crosses — instead of the single cell where it
 * happens to collide, so every photon contributes to every cell on its path. The next flight starts
 * at a collision point forced inside the pattern's cells (weight × their total probability × ω),
 * with a direction sampled from the phase function about the current one. Photons start uniformly inside the source voxel, heading along a direction drawn
 * from p(μ) about −L (the sunlight's propagation direction).
 *
 * Determinism: photon i uses RNG stream i of a fixed seed; photons are grouped in chunks (64, or
 * fewer when the tallies would pass 16 MB; never depending on the thread count) with their own
 * tallies, summed in chunk order, so the pattern is bit-identical for any number of threads.
 */
#include "cloud_light/pattern.h"

#include <stdlib.h>
#include <string.h>

#include "core/rng.h"
#include "core/util.h"

#define PATTERN_CHUNKS 64
#define PATTERN_TALLY_BYTES (16u << 20) /* cap on all chunks' tallies together */
#define PATTERN_SEED 0x5C477E25u

typedef struct pattern_ctx {
    const cu_pattern_desc *d;
    const cu_phase *phase;
    double table_norm; /* 1 / normalisation of the tabled phase function (1 when exact) */
    int R, side, count, nord, photons;
    double sig;       /* σ̄ per voxel length used by the walk */
    const int *lut;   /* (2R+1)^3 cube cell -> offset index, −1 outside the ball */
    double *tally;    /* chunks × nord × count */
    int chunks;       /* photon groups with their own tallies: depends on the sizes, never on threads */
} pattern_ctx;

static int cube_index(const pattern_ctx *c, int x, int y, int z) {
    return (x + c->R) + c->side * ((y + c->R) + c->side * (z + c->R));
}

/* One crossed cell of a flight: its pattern index and the flight's interval in it. */
typedef struct seg {
    int idx;
    double t0, t1, p;
} seg;

/* Expected-value tally of one straight flight from x along unit w: each ball cell crossed gets
 * weight·P(collision inside it). Stops when the flight leaves the (2R+1)³ cube (a straight line
 * never re-enters a convex box) or the survival probability is negligible. Records the tallied
 * cells in `sg` and returns their total collision probability. */
static double tally_flight(const pattern_ctx *c, double *F, cu_v3 x, cu_v3 w, double weight, seg *sg, int *nseg) {
    const double xs[3] = {x.x, x.y, x.z}, ws[3] = {w.x, w.y, w.z};
    int cell[3], step[3];
    double tmax[3], tdel[3];
    for (int k = 0; k < 3; k++) {
        cell[k] = (int)floor(xs[k] + 0.5);
        if (ws[k] > 0) {
            step[k] = 1;
            tmax[k] = (cell[k] + 0.5 - xs[k]) / ws[k];
            tdel[k] = 1.0 / ws[k];
        } else if (ws[k] < 0) {
            step[k] = -1;
            tmax[k] = (cell[k] - 0.5 - xs[k]) / ws[k];
            tdel[k] = -1.0 / ws[k];
        } else {
            step[k] = 0;
            tmax[k] = INFINITY;
            tdel[k] = INFINITY;
        }
    }
    double t = 0.0, surv = 1.0, total = 0.0;
    *nseg = 0;
    for (;;) {
        if (abs(cell[0]) > c->R || abs(cell[1]) > c->R || abs(cell[2]) > c->R) break;
        int k = tmax[0] < tmax[1] ? (tmax[0] < tmax[2] ? 0 : 2) : (tmax[1] < tmax[2] ? 1 : 2);
        double tn = tmax[k];
        double p = surv * -expm1(-c->sig * (tn - t));
        int idx = c->lut[cube_index(c, cell[0], cell[1], cell[2])];
        if (idx >= 0 && p > 0) {
            F[idx] += weight * p;
            total += p;
            seg *s = &sg[(*nseg)++];
            s->idx = idx;
            s->t0 = t;
            s->t1 = tn;
            s->p = p;
        }
        surv -= p;
        if (surv < 1e-14) break;
        t = tn;
        cell[k] += step[k];
        tmax[k] += tdel[k];
    }
    return total;
}

/* The next collision, forced inside the tallied cells: a cell in proportion to its probability,
 * then a point in it from the truncated exponential. The caller multiplies the weight by the
 * flight's total probability, so each order carries at most what the previous one delivered —
 * exactly, photon by photon, not only on average. */
static double forced_collision(const pattern_ctx *c, const seg *sg, int nseg, double total, cu_rng *r) {
    double u = cu_rng_f64(r) * total;
    int i = 0;
    while (i + 1 < nseg && u >= sg[i].p) {
        u -= sg[i].p;
        i++;
    }
    double len = sg[i].t1 - sg[i].t0;
    double q = -expm1(-c->sig * len);
    double v = cu_rng_f64(r);
    double t = sg[i].t0 - log1p(-v * q) / c->sig;
    if (!(t >= sg[i].t0)) t = sg[i].t0;
    if (t > sg[i].t1) t = sg[i].t1;
    return t;
}

/* Direction from the phase function about `in`; in table mode the photon weight carries
 * p_table/p_exact so the tabled phase function is what the pattern sees — renormalised
 * (table_norm = 1/(1/4π ∫ p_table dΩ)), because a coarse table integrates to more than 1 (+23% for
 * 181 entries at g = 0.99) and the pattern must not create energy. */
static cu_v3 scatter(const cu_phase *ph, double table_norm, cu_v3 in, cu_rng *r, double *weight) {
    cu_v3 o = cu_phase_sample(ph, in, r);
    if (ph->table) {
        double mu = cu_v3_dot(o, in);
        double e = cu_phase_eval_exact(ph->model, ph->g, mu);
        if (e > 0) *weight *= cu_phase_eval(ph, mu) / e * table_norm;
    }
    return o;
}

static void pattern_chunk(void *vctx, int chunk, int thread) {
    (void)thread;
    const pattern_ctx *c = vctx;
    double *T = c->tally + (size_t)chunk * (size_t)c->nord * (size_t)c->count;
    int per = (c->photons + c->chunks - 1) / c->chunks;
    int i0 = chunk * per, i1 = i0 + per;
    if (i1 > c->photons) i1 = c->photons;
    const uint64_t seed = c->d->seed ? c->d->seed : PATTERN_SEED;
    const cu_v3 prop = cu_v3_scale(c->d->sun_dir, -1.0);
    seg sg[3 * (2 * CU_PATTERN_MAX_RADIUS + 1) + 8]; /* a straight flight crosses at most 3·side cells of the cube */
    for (int i = i0; i < i1; i++) {
        cu_rng r = cu_rng_seed(seed, (uint64_t)i);
        cu_v3 x = cu_v3_make(cu_rng_f64(&r) - 0.5, cu_rng_f64(&r) - 0.5, cu_rng_f64(&r) - 0.5);
        double w = 1.0;
        cu_v3 dir = scatter(c->phase, c->table_norm, prop, &r, &w);
        for (int j = 0; j < c->nord; j++) {
            int nseg = 0;
            double total = tally_flight(c, T + (size_t)j * (size_t)c->count, x, dir, w, sg, &nseg);
            if (j + 1 == c->nord || nseg == 0 || !(total > 0)) break;
            /* Light colliding outside the ball is lost to the pattern; the rest scatters on. */
            x = cu_v3_add(x, cu_v3_scale(dir, forced_collision(c, sg, nseg, total, &r)));
            w *= total * c->d->albedo;
            if (w == 0.0) break;
            dir = scatter(c->phase, c->table_norm, dir, &r, &w);
        }
    }
}

cu_status cu_pattern_make(const cu_pattern_desc *d, cu_pattern *p, cu_error *err) {
    memset(p, 0, sizeof *p);
    if (d->radius < 1 || d->radius > CU_PATTERN_MAX_RADIUS) {
        cu_error_set(err, CU_EXIT_INPUT, "pattern: radius %d must lie in 1..%d", d->radius, CU_PATTERN_MAX_RADIUS);
        return CU_EXIT_INPUT;
    }
    if (d->orders < 2 || d->orders > CU_PATTERN_MAX_ORDERS) {
        cu_error_set(err, CU_EXIT_INPUT, "pattern: orders %d must lie in 2..%d", d->orders, CU_PATTERN_MAX_ORDERS);
        return CU_EXIT_INPUT;
    }
    if (!(d->sigma_h >= 0) || !isfinite(d->sigma_h)) {
        cu_error_set(err, CU_EXIT_INPUT, "pattern: voxel optical thickness %g must be finite and >= 0", d->sigma_h);
        return CU_EXIT_INPUT;
    }
    if (!(d->albedo >= 0 && d->albedo <= 1)) {
        cu_error_set(err, CU_EXIT_INPUT, "pattern: albedo %g must lie in [0, 1]", d->albedo);
        return CU_EXIT_INPUT;
    }
    if (d->photons < 0 || d->photons > (1 << 26)) {
        cu_error_set(err, CU_EXIT_INPUT, "pattern: photons %d must lie in 0..%d", d->photons, 1 << 26);
        return CU_EXIT_INPUT;
    }
    double sl = cu_v3_len(d->sun_dir);
    if (!(sl > 0) || !isfinite(sl)) {
        cu_error_set(err, CU_EXIT_INPUT, "pattern: sun direction must be a finite non-zero vector");
        return CU_EXIT_INPUT;
    }
    cu_pattern_desc dd = *d;
    dd.sun_dir = cu_v3_scale(d->sun_dir, 1.0 / sl);
    cu_phase iso = {CU_PHASE_ISOTROPIC, 0.0, 0, NULL};

    const int R = d->radius, side = 2 * R + 1, nord = d->orders - 1;
    const int cube = side * side * side;
    int *lut = malloc((size_t)cube * sizeof(int));
    p->offset = malloc((size_t)cube * 3 * sizeof(int));
    if (!lut || !p->offset) goto oom;
    int count = 0;
    for (int z = -R; z <= R; z++)
        for (int y = -R; y <= R; y++)
            for (int x = -R; x <= R; x++) {
                int ci = (x + R) + side * ((y + R) + side * (z + R));
                if (x * x + y * y + z * z <= R * R) {
                    lut[ci] = count;
                    p->offset[3 * count] = x;
                    p->offset[3 * count + 1] = y;
                    p->offset[3 * count + 2] = z;
                    count++;
                } else {
                    lut[ci] = -1;
                }
            }
    p->radius = R;
    p->orders = d->orders;
    p->count = count;
    p->sigma_h = d->sigma_h;
    p->frac = calloc((size_t)nord * (size_t)count, sizeof(double));
    p->weight = calloc((size_t)count, sizeof(float));
    /* Up to 64 chunks, fewer when the tallies would be large (R = 16, M = 16: 7 chunks). */
    size_t per_chunk = (size_t)nord * (size_t)count * sizeof(double);
    int chunks = (int)(PATTERN_TALLY_BYTES / per_chunk);
    if (chunks > PATTERN_CHUNKS) chunks = PATTERN_CHUNKS;
    if (chunks < 1) chunks = 1;
    double *tally = calloc((size_t)chunks * (size_t)nord * (size_t)count, sizeof(double));
    if (!p->frac || !p->weight || !tally) {
        free(tally);
        goto oom;
    }
    /* An optically vanishing medium is the limit σ̄h → 0 of the weights (finite); walk it with a
     * tiny positive σ̄ so the division below stays meaningful. */
    double sig = d->sigma_h > 1e-9 ? d->sigma_h : 1e-9;
    double table_norm = 1.0;
    if (d->phase && d->phase->table) {
        double ne = 0.0;
        cu_phase_table_error(d->phase, NULL, &ne);
        if (1.0 + ne > 0) table_norm = 1.0 / (1.0 + ne);
    }
    pattern_ctx ctx = {&dd, d->phase ? d->phase : &iso, table_norm, R, side, count, nord,
                       d->photons ? d->photons : CU_PATTERN_DEFAULT_PHOTONS, sig, lut, tally, chunks};
    cu_parallel_for(chunks, d->threads, pattern_chunk, &ctx);
    for (int ch = 0; ch < chunks; ch++) {
        const double *T = tally + (size_t)ch * (size_t)nord * (size_t)count;
        for (size_t k = 0; k < (size_t)nord * (size_t)count; k++) p->frac[k] += T[k];
    }
    for (size_t k = 0; k < (size_t)nord * (size_t)count; k++) p->frac[k] /= ctx.photons;
    for (int i = 0; i < count; i++) {
        double s = 0;
        for (int j = 0; j < nord; j++) s += p->frac[(size_t)j * (size_t)count + (size_t)i];
        p->weight[i] = (float)(s / (4.0 * CU_PI * sig));
    }
    free(tally);
    free(lut);
    return 0;
oom:
    free(lut);
    cu_pattern_free(p);
    cu_error_set(err, CU_EXIT_IO, "pattern: out of memory");
    return CU_EXIT_IO;
}

void cu_pattern_free(cu_pattern *p) {
    if (!p) return;
    free(p->offset);
    free(p->frac);
    free(p->weight);
    memset(p, 0, sizeof *p);
}

double cu_pattern_order_sum(const cu_pattern *p, int j) {
    if (!p || !p->frac || j < 1 || j >= p->orders) return 0.0;
    double s = 0;
    for (int i = 0; i < p->count; i++) s += p->frac[(size_t)(j - 1) * (size_t)p->count + (size_t)i];
    return s;
}
