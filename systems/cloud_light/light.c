/* light.c — light transport inside a voxel cloud: absorption and multiple scattering
 * (paper §5.1 absorption, §5.2 scattering; docs/contract.md §3; the contract is light.h).
 *
 * Absorption, fast mode (the paper's recursion): sweep the grid slice by slice along the sun's
 * dominant axis a, starting on the sun's side. The point one slice upstream of a voxel centre,
 * x + (h/|L_a|)·L, lies in the previous slice at a fractional offset that is the same for every
 * voxel, so τ(v) = τ interpolated at that point + ∫σt over the step of length h/|L_a| (Simpson with
 * the trilinear density at the step's midpoint: exact, because the step lies inside one cell of the
 * voxel-centre lattice). The only error of the mode is the interpolation of τ itself, which blurs
 * shadow edges sideways: the paper's bilinear, or (default) Catmull-Rom clamped to the four
 * nearest values, about 2.5× smaller in rms (docs/light.md).
 * Within a slice every voxel is independent (parallel over rows). Cells outside the grid count as
 * τ = 0 and ρ = 0 (a ray that leaves the box toward the sun never re-enters it).
 * Absorption, exact mode (the reference): per voxel, march toward the sun through the trilinear
 * density field, splitting the ray where it crosses a plane of voxel centres; inside each piece
 * the trilinear field is a cubic in the ray parameter, so Simpson's rule on the piece is exact and
 * the whole τ is exact up to rounding. It stops once τ > 200 (exp(−τ) is 0 in float long before),
 * and skips the pieces in lattice cells whose 8 corners are all empty.
 * Scattering: the reference pattern (pattern.c) computed once per call, then ms = h·(weight ⊛ S)
 * with S = σs·exp(−τ), gathered per target row so it vectorises and needs no locking; only voxels
 * within one cell of a non-empty voxel get ms (the only ones a trilinear ray sample with σs > 0
 * ever reads). Opt-in far field (pattern_far_radius > R, beyond the paper): the pattern's part
 * R < |d| <= R_far is applied on blocks of voxels and interpolated back (see far_field below).
 * Denormals: exp(−τ) below 1e-30 is flushed to 0 and so are S and ms, so an optically enormous
 * cloud (τ ~ 1e4) costs no more than a thin one.
 * Determinism: every output value is computed from inputs in a fixed order by one item, so the
 * result is byte-identical for any thread count.
 */
#include "cloud_light/light.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_light/pattern.h"
#include "cloud_light/photons.h"
#include "core/util.h"
#include "scene/scene.h"

#define LIGHT_TINY 1e-30f
#define LIGHT_EXACT_TAU_STOP 200.0

/* The share f of the scattering that travels with the direct light (light.h ms_peak, ms_peak_angle)
 * and the mean cosine *pcos of that peak light about −L: by truncation, the truncated peak's own
 * mean cosine; delta-M's peak is a delta in the scaled transport, but the light it stands for
 * (scattered forward a few times) is spread: <μ>² is what the sweep of docs/light.md §10 chose. */
static double peak_fraction(const cu_light_params *p, double *pcos) {
    double g1 = p->phase ? cu_phase_mean_cosine(p->phase->model, p->phase->g) : 0.0, rc;
    *pcos = 1.0;
    if (!p->phase || !(g1 > 0)) return 0.0;
    if (p->ms_peak_angle > 0) return cu_phase_truncation(p->phase->model, p->phase->g, cos(p->ms_peak_angle * CU_PI / 180.0), pcos, &rc);
    if (!(p->ms_peak > 0)) return 0.0;
    *pcos = g1 * g1;
    double fm = g1 < 0.999 ? g1 : 0.999; /* as cu_light_delta_m clamps it */
    return p->ms_peak < fm ? p->ms_peak : fm;
}

static float flush_exp(float tau) {
    if (!(tau < 69.0f)) return 0.0f; /* exp(−69) ≈ 1e-30; also catches NaN */
    float e = expf(-tau);
    return e < LIGHT_TINY ? 0.0f : e;
}

/* ---- absorption, upstream mode ---------------------------------------------------------- */

/* The sweep works on two padded, contiguous copies of a slice (the previous and the current),
 * UP_PAD zero cells wide on every side, so the inner loop has no bounds checks; the
 * zero border is exactly "outside the grid: τ = 0, ρ = 0". */
#define UP_PAD 3

/* Slices smaller than this run on one thread: cu_parallel_for starts its threads per call, which
 * costs more than a small slice's work. */
#define UP_MIN_PARALLEL_CELLS 16384

typedef struct up_ctx {
    int nb, nc, pb;            /* slice size along b and c; padded row length */
    const float *Rp, *Rc, *Tp; /* previous ρ, current ρ, previous τ (padded) */
    float *Tc;                 /* current τ (padded) */
    int fb, fc;                /* integer part of the upstream offset along b and c */
    float w[4];                /* bilinear weights (b0c0, b1c0, b0c1, b1c1) of the upstream point */
    int mb, mc;                /* integer part of the step midpoint's offset (half the upstream one) */
    float wm[4];               /* its bilinear weights, in both slices */
    float sixth;               /* (β·h/|L_a|)/6: Simpson factor per unit density */
    int cubic;                 /* τ by clamped Catmull-Rom instead of bilinear */
    float bw[4], cw[4];        /* Catmull-Rom weights along b and c */
    int rows_per_item;
} up_ctx;

static void up_rows(void *vctx, int item, int thread) {
    (void)thread;
    const up_ctx *u = vctx;
    const int pb = u->pb;
    int ic0 = item * u->rows_per_item, ic1 = ic0 + u->rows_per_item;
    if (ic1 > u->nc) ic1 = u->nc;
    const int du = u->fc * pb + u->fb, dm = u->mc * pb + u->mb;
    for (int ic = ic0; ic < ic1; ic++) {
        const int row = (ic + UP_PAD) * pb + UP_PAD;
        const float *Rp = u->Rp + row, *Rc = u->Rc + row, *Tp = u->Tp + row;
        float *Tc = u->Tc + row;
        for (int ib = 0; ib < u->nb; ib++) {
            const int q = ib + du, m = ib + dm;
            float r = u->w[0] * Rp[q] + u->w[1] * Rp[q + 1] + u->w[2] * Rp[q + pb] + u->w[3] * Rp[q + pb + 1];
            float mid = 0.5f * (u->wm[0] * (Rc[m] + Rp[m]) + u->wm[1] * (Rc[m + 1] + Rp[m + 1]) +
                                u->wm[2] * (Rc[m + pb] + Rp[m + pb]) + u->wm[3] * (Rc[m + pb + 1] + Rp[m + pb + 1]));
            float t;
            if (u->cubic) {
                /* Catmull-Rom in b and c, clamped to the range of the four nearest values so it
                 * never over- or undershoots (a shadow edge stays monotone, τ stays >= 0). */
                t = 0.0f;
                for (int qc = 0; qc < 4; qc++) {
                    const float *T = Tp + q + (qc - 1) * pb;
                    t += u->cw[qc] * (u->bw[0] * T[-1] + u->bw[1] * T[0] + u->bw[2] * T[1] + u->bw[3] * T[2]);
                }
                float a0 = Tp[q], a1 = Tp[q + 1], a2 = Tp[q + pb], a3 = Tp[q + pb + 1];
                /* plain comparisons, not fminf/fmaxf: those are library calls at -O2 */
                float lo01 = a0 < a1 ? a0 : a1, lo23 = a2 < a3 ? a2 : a3, lo = lo01 < lo23 ? lo01 : lo23;
                float hi01 = a0 > a1 ? a0 : a1, hi23 = a2 > a3 ? a2 : a3, hi = hi01 > hi23 ? hi01 : hi23;
                t = t < lo ? lo : (t > hi ? hi : t);
            } else {
                t = u->w[0] * Tp[q] + u->w[1] * Tp[q + 1] + u->w[2] * Tp[q + pb] + u->w[3] * Tp[q + pb + 1];
            }
            /* Simpson on the step: the step lies in one cell of the centre lattice, where the
             * trilinear density is a cubic along it, so this part is exact. */
            Tc[ib] = t + u->sixth * (Rc[ib] + 4.0f * mid + r);
        }
    }
}

/* Catmull-Rom weights of the taps −1, 0, 1, 2 for a fraction f in [0, 1). */
static void catmull_rom(double f, float w[4]) {
    double f2 = f * f, f3 = f2 * f;
    w[0] = (float)(0.5 * (-f3 + 2 * f2 - f));
    w[1] = (float)(0.5 * (3 * f3 - 5 * f2 + 2));
    w[2] = (float)(0.5 * (-3 * f3 + 4 * f2 + f));
    w[3] = (float)(0.5 * (f3 - f2));
}

static void bilinear(double fb, double fc, float w[4]) {
    w[0] = (float)((1 - fb) * (1 - fc));
    w[1] = (float)(fb * (1 - fc));
    w[2] = (float)((1 - fb) * fc);
    w[3] = (float)(fb * fc);
}

static cu_status absorb_upstream(const cu_grid *g, cu_v3 L, double beta, int cubic, int threads, float *tau) {
    const int n[3] = {g->nx, g->ny, g->nz};
    const size_t st[3] = {1, (size_t)g->nx, (size_t)g->nx * (size_t)g->ny};
    const double l[3] = {L.x, L.y, L.z};
    const int a = fabs(l[0]) >= fabs(l[1]) ? (fabs(l[0]) >= fabs(l[2]) ? 0 : 2) : (fabs(l[1]) >= fabs(l[2]) ? 1 : 2);
    const int b = a == 0 ? 1 : 0, c = a == 2 ? 1 : 2; /* b has the smaller stride */
    up_ctx u;
    memset(&u, 0, sizeof u);
    u.nb = n[b];
    u.nc = n[c];
    u.pb = u.nb + 2 * UP_PAD;
    const size_t plane = (size_t)u.pb * (size_t)(u.nc + 2 * UP_PAD);
    float *buf = calloc(4 * plane, sizeof(float));
    if (!buf) return CU_EXIT_IO;
    float *R[2] = {buf, buf + plane}, *T[2] = {buf + 2 * plane, buf + 3 * plane};
    const double la = fabs(l[a]);
    const double ob = l[b] / la, oc = l[c] / la;
    const double fb = floor(ob), fc = floor(oc);
    u.fb = (int)fb;
    u.fc = (int)fc;
    bilinear(ob - fb, oc - fc, u.w);
    const double mbh = floor(0.5 * ob), mch = floor(0.5 * oc);
    u.mb = (int)mbh;
    u.mc = (int)mch;
    bilinear(0.5 * ob - mbh, 0.5 * oc - mch, u.wm);
    catmull_rom(ob - fb, u.bw);
    catmull_rom(oc - fc, u.cw);
    u.cubic = cubic;
    u.sixth = (float)(beta * g->voxel / la / 6.0);
    /* Rows go in blocks, one block per thread. */
    int nthreads = threads > 0 ? threads : cu_cpu_count();
    if ((size_t)u.nb * (size_t)u.nc < (size_t)UP_MIN_PARALLEL_CELLS) nthreads = 1;
    u.rows_per_item = (u.nc + nthreads - 1) / nthreads;
    const int items = (u.nc + u.rows_per_item - 1) / u.rows_per_item;
    const int na = n[a];
    for (int s = 0; s < na; s++) {
        const int k = l[a] > 0 ? na - 1 - s : s;
        float *Rc = R[s & 1], *Tc = T[s & 1];
        /* the previous slice's buffers are R/T[(s+1)&1], zero before the first slice */
        for (int ic = 0; ic < u.nc; ic++) {
            float *dst = Rc + (size_t)(ic + UP_PAD) * (size_t)u.pb + UP_PAD;
            const float *src = g->density + (size_t)k * st[a] + (size_t)ic * st[c];
            if (st[b] == 1) {
                for (int ib = 0; ib < u.nb; ib++) dst[ib] = src[ib] > 0 ? src[ib] : 0.0f;
            } else {
                for (int ib = 0; ib < u.nb; ib++) {
                    float r = src[(size_t)ib * st[b]];
                    dst[ib] = r > 0 ? r : 0.0f;
                }
            }
        }
        u.Rc = Rc;
        u.Tc = Tc;
        u.Rp = R[(s + 1) & 1];
        u.Tp = T[(s + 1) & 1];
        cu_parallel_for(items, nthreads, up_rows, &u);
        for (int ic = 0; ic < u.nc; ic++) {
            const float *src = Tc + (size_t)(ic + UP_PAD) * (size_t)u.pb + UP_PAD;
            float *dst = tau + (size_t)k * st[a] + (size_t)ic * st[c];
            if (st[b] == 1)
                memcpy(dst, src, (size_t)u.nb * sizeof(float));
            else
                for (int ib = 0; ib < u.nb; ib++) dst[(size_t)ib * st[b]] = src[ib];
        }
    }
    free(buf);
    return 0;
}

/* ---- absorption, exact mode ------------------------------------------------------------- */

/* Trilinear density in voxel-centre coordinates (voxel i's centre at i), zero outside. */
static double tri_density(const cu_grid *g, double u, double v, double w) {
    if (!(u > -1.0 && u < g->nx && v > -1.0 && v < g->ny && w > -1.0 && w < g->nz)) return 0.0;
    double fu = floor(u), fv = floor(v), fw = floor(w);
    int i = (int)fu, j = (int)fv, k = (int)fw;
    double tx = u - fu, ty = v - fv, tz = w - fw;
    double acc = 0.0;
    for (int c = 0; c < 8; c++) {
        int ii = i + (c & 1), jj = j + ((c >> 1) & 1), kk = k + ((c >> 2) & 1);
        if (ii < 0 || jj < 0 || kk < 0 || ii >= g->nx || jj >= g->ny || kk >= g->nz) continue;
        double r = g->density[cu_grid_index(g, ii, jj, kk)];
        if (!(r > 0)) continue;
        acc += ((c & 1) ? tx : 1.0 - tx) * (((c >> 1) & 1) ? ty : 1.0 - ty) * (((c >> 2) & 1) ? tz : 1.0 - tz) * r;
    }
    return acc;
}

typedef struct ex_ctx {
    const cu_grid *g;
    double l[3];
    double beta;
    float *tau;
    /* Empty-space skipping: occ[(i+1) + (nx+1)·((j+1) + (ny+1)·(k+1))] is 0 when all 8 voxel
     * centres of the lattice cell (i..i+1, j..j+1, k..k+1), i in −1..n−1, are empty: the trilinear
     * density is then 0 inside it and on its faces, and a ray piece through it adds nothing. */
    const unsigned char *occ;
} ex_ctx;

static double tau_exact_at(const ex_ctx *e, int x, int y, int z) {
    const cu_grid *g = e->g;
    const int u0[3] = {x, y, z}, n[3] = {g->nx, g->ny, g->nz};
    double tnext[3], dt[3], tend = INFINITY;
    for (int k = 0; k < 3; k++) {
        double lk = e->l[k];
        if (lk > 0) {
            dt[k] = 1.0 / lk;
            tend = fmin(tend, (n[k] - u0[k]) / lk);
        } else if (lk < 0) {
            dt[k] = -1.0 / lk;
            tend = fmin(tend, (u0[k] + 1) / -lk);
        } else {
            dt[k] = INFINITY;
        }
        tnext[k] = dt[k];
    }
    const double scale = e->beta * g->voxel; /* optical depth per unit density per voxel length */
    double t0 = 0.0, f0 = g->density[cu_grid_index(g, x, y, z)], acc = 0.0;
    if (!(f0 > 0)) f0 = 0.0;
    while (t0 < tend) {
        double t1 = fmin(fmin(tnext[0], tnext[1]), fmin(tnext[2], tend));
        for (int k = 0; k < 3; k++)
            if (tnext[k] <= t1) tnext[k] += dt[k];
        double tm = 0.5 * (t0 + t1);
        double mx = x + e->l[0] * tm, my = y + e->l[1] * tm, mz = z + e->l[2] * tm;
        int ci = (int)floor(mx) + 1, cj = (int)floor(my) + 1, ck = (int)floor(mz) + 1;
        double f1 = 0.0;
        if (ci >= 0 && cj >= 0 && ck >= 0 && ci <= g->nx && cj <= g->ny && ck <= g->nz &&
            e->occ[(size_t)ci + (size_t)(g->nx + 1) * ((size_t)cj + (size_t)(g->ny + 1) * (size_t)ck)]) {
            double fm = tri_density(g, mx, my, mz);
            f1 = tri_density(g, x + e->l[0] * t1, y + e->l[1] * t1, z + e->l[2] * t1);
            acc += (t1 - t0) * (f0 + 4.0 * fm + f1) / 6.0;
        }
        if (acc * scale > LIGHT_EXACT_TAU_STOP) break;
        t0 = t1;
        f0 = f1;
    }
    return acc * scale;
}

static void ex_slice(void *vctx, int z, int thread) {
    (void)thread;
    const ex_ctx *e = vctx;
    for (int y = 0; y < e->g->ny; y++)
        for (int x = 0; x < e->g->nx; x++) e->tau[cu_grid_index(e->g, x, y, z)] = (float)tau_exact_at(e, x, y, z);
}

static cu_status absorb_exact(const cu_grid *g, cu_v3 L, double beta, int threads, float *tau) {
    const int ox = g->nx + 1, oy = g->ny + 1, oz = g->nz + 1;
    unsigned char *occ = calloc((size_t)ox * (size_t)oy * (size_t)oz, 1);
    if (!occ) return CU_EXIT_IO;
    for (int k = 0; k < g->nz; k++)
        for (int j = 0; j < g->ny; j++)
            for (int i = 0; i < g->nx; i++) {
                if (!(g->density[cu_grid_index(g, i, j, k)] > 0)) continue;
                /* voxel (i,j,k) is a corner of the lattice cells i−1..i (stored at i..i+1) */
                for (int c = 0; c < 8; c++)
                    occ[(size_t)(i + (c & 1)) + (size_t)ox * ((size_t)(j + ((c >> 1) & 1)) + (size_t)oy * (size_t)(k + (c >> 2)))] = 1;
            }
    ex_ctx e = {g, {L.x, L.y, L.z}, beta, tau, occ};
    cu_parallel_for(g->nz, threads, ex_slice, &e);
    free(occ);
    return 0;
}

/* ---- exp(−τ), in place ---------------------------------------------------------------- */

typedef struct exp_ctx {
    float *v;
    size_t n, per;
    float k;     /* delta-M: 1 − ω·f, and peak[i] = exp(−k·τ) − exp(−τ); 1: no peak */
    float *peak;
} exp_ctx;

static void exp_chunk(void *vctx, int item, int thread) {
    (void)thread;
    const exp_ctx *c = vctx;
    size_t i0 = (size_t)item * c->per, i1 = i0 + c->per;
    if (i1 > c->n) i1 = c->n;
    if (!c->peak)
        for (size_t i = i0; i < i1; i++) c->v[i] = flush_exp(c->v[i]);
    else
        for (size_t i = i0; i < i1; i++) {
            float d = flush_exp(c->v[i]), e = flush_exp(c->k * c->v[i]) - d;
            c->peak[i] = e < LIGHT_TINY ? 0.0f : e;
            c->v[i] = d;
        }
}

void cu_light_delta_m(double f, double sigma, double omega, double g1, double *sigma_s, double *omega_s, double *g_s) {
    double fm = g1 < 0.999 ? g1 : 0.999;
    if (f > fm) f = fm;
    if (!(f > 0)) {
        *sigma_s = sigma, *omega_s = omega, *g_s = g1;
        return;
    }
    double k = 1.0 - omega * f; /* >= 1 − f > 0 */
    double gs = (g1 - f) / (1.0 - f);
    *sigma_s = sigma * k;
    *omega_s = omega * (1.0 - f) / k;
    *g_s = gs < 0 ? 0.0 : (gs > 0.999 ? 0.999 : gs);
}

/* ---- scattering: the pattern convolution --------------------------------------------------- */

typedef struct conv_ctx {
    const cu_grid *g;
    const cu_pattern *pat;
    const float *S;
    const int *rlo, *rhi;   /* per (y,z) row of S: first/last x with S > 0, −1 when none */
    const int *dlo, *dhi;   /* per (y,z) row of ρ: first/last x with ρ > 0, −1 when none */
    const int *grp;         /* start index of each (dy,dz) group in the pattern, ngrp + 1 entries */
    int ngrp;
    float *ms;
    const float *far;       /* coarse far-field ms (NULL: none), block B, size fc[0..2] */
    int fB, fc[3];
} conv_ctx;

/* Trilinear interpolation of the coarse far field at fine voxel (x, y, z): block I's value sits at
 * the block's centre, fine index B·I + (B−1)/2; clamped to the edge cells outside that range. */
static float far_at(const conv_ctx *c, int x, int y, int z) {
    const int idx[3] = {x, y, z};
    int i0[3], i1[3];
    float f[3];
    for (int k = 0; k < 3; k++) {
        float u = ((float)idx[k] - 0.5f * (float)(c->fB - 1)) / (float)c->fB;
        if (u < 0) u = 0;
        if (u > (float)(c->fc[k] - 1)) u = (float)(c->fc[k] - 1);
        i0[k] = (int)u;
        i1[k] = i0[k] + 1 < c->fc[k] ? i0[k] + 1 : i0[k];
        f[k] = u - (float)i0[k];
    }
    float v = 0.0f;
    for (int q = 0; q < 8; q++) {
        int ii = (q & 1) ? i1[0] : i0[0], jj = (q & 2) ? i1[1] : i0[1], kk = (q & 4) ? i1[2] : i0[2];
        float w = ((q & 1) ? f[0] : 1.0f - f[0]) * ((q & 2) ? f[1] : 1.0f - f[1]) * ((q & 4) ? f[2] : 1.0f - f[2]);
        v += w * c->far[(size_t)ii + (size_t)c->fc[0] * ((size_t)jj + (size_t)c->fc[1] * (size_t)kk)];
    }
    return v;
}

/* acc += w·s over n floats. Written in blocks of 8 so the compiler's basic-block vectoriser
 * uses SIMD at -O2 (its loop vectoriser does not, for loops of unknown length). */
static void axpy(float *restrict acc, const float *restrict s, float w, int n) {
    int i = 0;
    for (; i + 8 <= n; i += 8) {
        acc[i] += w * s[i];
        acc[i + 1] += w * s[i + 1];
        acc[i + 2] += w * s[i + 2];
        acc[i + 3] += w * s[i + 3];
        acc[i + 4] += w * s[i + 4];
        acc[i + 5] += w * s[i + 5];
        acc[i + 6] += w * s[i + 6];
        acc[i + 7] += w * s[i + 7];
    }
    for (; i < n; i++) acc[i] += w * s[i];
}

static void conv_slice(void *vctx, int z, int thread) {
    (void)thread;
    const conv_ctx *c = vctx;
    const cu_grid *g = c->g;
    const int nx = g->nx, ny = g->ny, nz = g->nz;
    const float h = (float)g->voxel;
    float *acc = malloc((size_t)nx * sizeof(float));
    for (int y = 0; y < ny; y++) {
        float *out = c->ms + cu_grid_index(g, 0, y, z);
        /* Target range: within one cell of a non-empty voxel of the 9 neighbouring rows. */
        int x0 = nx, x1 = -1;
        for (int dz = -1; dz <= 1; dz++)
            for (int dy = -1; dy <= 1; dy++) {
                int yy = y + dy, zz = z + dz;
                if (yy < 0 || zz < 0 || yy >= ny || zz >= nz) continue;
                int r = yy + ny * zz;
                if (c->dlo[r] < 0) continue;
                if (c->dlo[r] - 1 < x0) x0 = c->dlo[r] - 1;
                if (c->dhi[r] + 1 > x1) x1 = c->dhi[r] + 1;
            }
        if (x0 < 0) x0 = 0;
        if (x1 > nx - 1) x1 = nx - 1;
        if (!acc || x1 < x0) {
            memset(out, 0, (size_t)nx * sizeof(float));
            continue;
        }
        for (int x = x0; x <= x1; x++) acc[x] = 0.0f;
        for (int q = 0; q < c->ngrp; q++) {
            const int *o = c->pat->offset + 3 * c->grp[q];
            int sy = y - o[1], sz = z - o[2];
            if (sy < 0 || sz < 0 || sy >= ny || sz >= nz) continue;
            int r = sy + ny * sz;
            if (c->rlo[r] < 0) continue;
            const float *src = c->S + cu_grid_index(g, 0, sy, sz);
            for (int i = c->grp[q]; i < c->grp[q + 1]; i++) {
                int dx = c->pat->offset[3 * i];
                float w = c->pat->weight[i];
                /* target x reads source x − dx, which must lie in the source row's extent */
                int a = c->rlo[r] + dx, b = c->rhi[r] + dx;
                if (a < x0) a = x0;
                if (b > x1) b = x1;
                if (a <= b) axpy(acc + a, src - dx + a, w, b - a + 1);
            }
        }
        if (c->far)
            for (int x = x0; x <= x1; x++) acc[x] += far_at(c, x, y, z) / h;
        for (int x = 0; x < nx; x++) {
            float v = (x >= x0 && x <= x1) ? acc[x] * h : 0.0f;
            out[x] = v < LIGHT_TINY ? 0.0f : v;
        }
    }
    if (!acc) memset(c->ms + cu_grid_index(g, 0, 0, z), 0, (size_t)nx * (size_t)ny * sizeof(float));
    free(acc);
}

/* Row extents of positive values, the cheap sparsity map the convolution uses. */
static void row_extents(const cu_grid *g, const float *v, int *lo, int *hi) {
    for (int z = 0; z < g->nz; z++)
        for (int y = 0; y < g->ny; y++) {
            const float *row = v + cu_grid_index(g, 0, y, z);
            int a = -1, b = -1;
            for (int x = 0; x < g->nx; x++)
                if (row[x] > 0) {
                    if (a < 0) a = x;
                    b = x;
                }
            lo[y + g->ny * z] = a;
            hi[y + g->ny * z] = b;
        }
}

/* ---- far field: the pattern beyond R on a coarse grid ----------------------------------- */

/* Beyond the near radius R the pattern is smooth, so its part R < |d| <= R_far is applied on blocks
 * of B³ voxels: the block-mean source Sc, a coarse kernel Kc, and trilinear prolongation back to the
 * voxels. Kc(D) = (1/B³) Σ_{target sub-positions} Σ_{far offsets d whose source falls in block −D}
 * W(d): exact when S is constant within each block, and the near/far split is done on the fine
 * offsets, so nothing is counted twice or left out at the seam. */
typedef struct far_ctx {
    int B, nc[3], pc[3], Dr; /* block, coarse size, padded coarse size, kernel half-width */
    const float *Sp;         /* padded block means, pc[0]·pc[1]·pc[2] */
    const int *off;          /* kernel offsets (3 per entry), sorted by (dz, dy, dx) */
    const float *w;
    const int *grp;
    int ngrp;
    float *out;              /* nc[0]·nc[1]·nc[2] */
    float h;
} far_ctx;

static void far_slice(void *vctx, int z, int thread) {
    (void)thread;
    const far_ctx *c = vctx;
    const int nx = c->nc[0];
    for (int y = 0; y < c->nc[1]; y++) {
        float *acc = c->out + (size_t)nx * ((size_t)y + (size_t)c->nc[1] * (size_t)z);
        for (int x = 0; x < nx; x++) acc[x] = 0.0f;
        for (int q = 0; q < c->ngrp; q++) {
            const int *o = c->off + 3 * c->grp[q];
            int sy = y - o[1] + c->Dr, sz = z - o[2] + c->Dr;
            const float *row = c->Sp + (size_t)c->pc[0] * ((size_t)sy + (size_t)c->pc[1] * (size_t)sz) + c->Dr;
            for (int i = c->grp[q]; i < c->grp[q + 1]; i++) axpy(acc, row - c->off[3 * i], c->w[i], nx);
        }
        for (int x = 0; x < nx; x++) acc[x] *= c->h;
    }
}

static int floor_div(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

/* Builds the coarse far field of `pat` (offsets with |d|² > R²) into *far_out (malloc'd, sizes in
 * fc[3], block *B_out). Returns 0, or CU_EXIT_IO. */
static cu_status far_field(const cu_grid *g, const cu_pattern *pat, int R, const float *S, int threads,
                           float **far_out, int fc[3], int *B_out) {
    const int Rf = pat->radius;
    const int B = (Rf + 3) / 4 < 2 ? 2 : (Rf + 3) / 4;
    const int Dr = (Rf + B - 1) / B + 1;
    const int side = 2 * Dr + 1;
    const int n[3] = {g->nx, g->ny, g->nz};
    far_ctx c;
    memset(&c, 0, sizeof c);
    c.B = B;
    c.Dr = Dr;
    c.h = (float)g->voxel;
    for (int k = 0; k < 3; k++) {
        c.nc[k] = (n[k] + B - 1) / B;
        c.pc[k] = c.nc[k] + 2 * Dr;
        fc[k] = c.nc[k];
    }
    const size_t ncoarse = (size_t)c.nc[0] * (size_t)c.nc[1] * (size_t)c.nc[2];
    const size_t npad = (size_t)c.pc[0] * (size_t)c.pc[1] * (size_t)c.pc[2];
    const size_t cube = (size_t)side * (size_t)side * (size_t)side;
    double *K = calloc(cube, sizeof(double));
    float *Sp = calloc(npad, sizeof(float));
    float *out = malloc(ncoarse * sizeof(float));
    int *off = malloc(cube * 3 * sizeof(int));
    float *w = malloc(cube * sizeof(float));
    int *grp = malloc((cube + 1) * sizeof(int));
    if (!K || !Sp || !out || !off || !w || !grp) {
        free(K);
        free(Sp);
        free(out);
        free(off);
        free(w);
        free(grp);
        return CU_EXIT_IO;
    }
    const double inv = 1.0 / ((double)B * B * B);
    for (int i = 0; i < pat->count; i++) {
        const int *d = pat->offset + 3 * i;
        if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= R * R) continue;
        for (int pz = 0; pz < B; pz++)
            for (int py = 0; py < B; py++)
                for (int px = 0; px < B; px++) {
                    int Dx = -floor_div(px - d[0], B), Dy = -floor_div(py - d[1], B), Dz = -floor_div(pz - d[2], B);
                    K[(Dx + Dr) + side * ((Dy + Dr) + side * (Dz + Dr))] += pat->weight[i] * inv;
                }
    }
    int count = 0, ngrp = 0;
    for (int z = -Dr; z <= Dr; z++)
        for (int y = -Dr; y <= Dr; y++)
            for (int x = -Dr; x <= Dr; x++) {
                double v = K[(x + Dr) + side * ((y + Dr) + side * (z + Dr))];
                if (!(v > 0)) continue;
                if (count == 0 || off[3 * count - 2] != y || off[3 * count - 1] != z) grp[ngrp++] = count;
                off[3 * count] = x;
                off[3 * count + 1] = y;
                off[3 * count + 2] = z;
                w[count] = (float)v;
                count++;
            }
    grp[ngrp] = count;
    /* Block means of S (cells past the grid's edge count as 0). */
    for (int z = 0; z < g->nz; z++)
        for (int y = 0; y < g->ny; y++)
            for (int x = 0; x < g->nx; x++) {
                float v = S[cu_grid_index(g, x, y, z)];
                if (v == 0.0f) continue;
                size_t I = (size_t)(x / B + Dr) + (size_t)c.pc[0] * ((size_t)(y / B + Dr) + (size_t)c.pc[1] * (size_t)(z / B + Dr));
                Sp[I] += (float)(v * inv);
            }
    c.Sp = Sp;
    c.off = off;
    c.w = w;
    c.grp = grp;
    c.ngrp = ngrp;
    c.out = out;
    cu_parallel_for(c.nc[2], threads, far_slice, &c);
    free(K);
    free(Sp);
    free(off);
    free(w);
    free(grp);
    *far_out = out;
    *B_out = B;
    return 0;
}

/* The optional angular shape of ms (light.h): order n = j + 1 arrives after j flights, each
 * scattering narrows the spread about −L by one factor of the mean cosine (the HG composition
 * rule), so its lobe is HG(<μ>^n); its weight is its share of the energy (energy[j − 1], j = 1..M−1,
 * from the pattern or the photons). Orders past the last lobe join it (<μ>^n ≈ 0 there). */
static void set_lobes(cu_light_field *out, const cu_phase *phase, const double *energy, int M) {
    double wsum = 0, mc = phase ? cu_phase_mean_cosine(phase->model, phase->g) : 0.0;
    int nl = M - 1 < CU_LIGHT_MS_LOBES ? M - 1 : CU_LIGHT_MS_LOBES;
    memset(out->ms_lobe_w, 0, sizeof out->ms_lobe_w);
    for (int j = 1; j <= M - 1; j++) {
        int l = j <= nl ? j : nl;
        out->ms_lobe_w[l - 1] += energy[j - 1];
        out->ms_lobe_g[l - 1] = pow(mc, (double)(l + 1));
        wsum += energy[j - 1];
    }
    if (wsum > 0) {
        for (int j = 0; j < nl; j++) out->ms_lobe_w[j] /= wsum;
        out->ms_lobes = nl;
    }
}

static cu_status scatter(const cu_grid *g, const cu_light_params *p, cu_v3 L, const cu_phase *phase,
                         cu_light_field *out, cu_light_timings *tm, cu_error *err) {
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    /* Representative density of the pattern's medium: the caller's, or the mean of the cloud. */
    double rho_bar = p->pattern_density;
    if (!(rho_bar > 0)) {
        double sum = 0;
        size_t cnt = 0;
        for (size_t i = 0; i < n; i++)
            if (g->density[i] > 0) {
                sum += g->density[i];
                cnt++;
            }
        rho_bar = cnt ? sum / (double)cnt : 0.0;
    }
    if (!(rho_bar > 0)) return 0; /* empty cloud: no scattering */
    double t0 = cu_wall_seconds();
    cu_pattern pat;
    const int R = p->pattern_radius;
    const int far = p->pattern_far_radius > R ? p->pattern_far_radius : 0;
    cu_pattern_desc pd = {L, phase, p->extinction * rho_bar * g->voxel, p->albedo, far ? far : R, p->orders,
                          p->pattern_photons, p->threads, 0};
    cu_status st = cu_pattern_make(&pd, &pat, err);
    if (st) return st;
    double t1 = cu_wall_seconds();
    if (tm) tm->pattern = t1 - t0;
    {
        double energy[CU_PATTERN_MAX_ORDERS];
        for (int j = 1; j < pat.orders; j++) energy[j - 1] = cu_pattern_order_sum(&pat, j);
        set_lobes(out, phase, energy, pat.orders);
    }

    float *S = malloc(n * sizeof(float));
    size_t rows = (size_t)g->ny * (size_t)g->nz;
    int *ext = malloc(4 * rows * sizeof(int));
    int *grp = malloc(((size_t)pat.count + 1) * sizeof(int));
    float *farv = NULL;
    int fc[3] = {0, 0, 0}, fB = 0;
    if (!S || !ext || !grp) goto oom;
    const float ss = (float)(p->extinction * p->albedo);
    for (size_t i = 0; i < n; i++) {
        float r = g->density[i] > 0 ? g->density[i] : 0.0f;
        float v = ss * r * out->direct[i];
        S[i] = v < LIGHT_TINY ? 0.0f : v;
    }
    if (far) {
        if (far_field(g, &pat, R, S, p->threads, &farv, fc, &fB)) goto oom;
        /* The voxels keep the near part |d| <= R (filtering keeps the (dz, dy, dx) order). */
        int k = 0;
        for (int i = 0; i < pat.count; i++) {
            const int *d = pat.offset + 3 * i;
            if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > R * R) continue;
            int dx = d[0], dy = d[1], dz = d[2];
            pat.offset[3 * k] = dx;
            pat.offset[3 * k + 1] = dy;
            pat.offset[3 * k + 2] = dz;
            pat.weight[k] = pat.weight[i];
            k++;
        }
        pat.count = k; /* frac keeps the full pattern's layout; only offset/weight are used below */
    }
    row_extents(g, S, ext, ext + rows);
    row_extents(g, g->density, ext + 2 * rows, ext + 3 * rows);
    int ngrp = 0;
    for (int i = 0; i < pat.count; i++)
        if (i == 0 || pat.offset[3 * i + 1] != pat.offset[3 * i - 2] || pat.offset[3 * i + 2] != pat.offset[3 * i - 1])
            grp[ngrp++] = i;
    grp[ngrp] = pat.count;
    conv_ctx cc = {g, &pat, S, ext, ext + rows, ext + 2 * rows, ext + 3 * rows, grp, ngrp, out->ms,
                   farv, fB, {fc[0], fc[1], fc[2]}};
    cu_parallel_for(g->nz, p->threads, conv_slice, &cc);
    if (tm) tm->scattering = cu_wall_seconds() - t1;
    free(S);
    free(ext);
    free(grp);
    free(farv);
    cu_pattern_free(&pat);
    return 0;
oom:
    free(S);
    free(ext);
    free(grp);
    free(farv);
    cu_pattern_free(&pat);
    cu_error_set(err, CU_EXIT_IO, "light: out of memory for the scattering buffers");
    return CU_EXIT_IO;
}

/* ---- per-view tallies: the angular shape smoothed, the amplitude kept ------------------------
 * The tally toward a view is noisy where the phase function toward it is large (looking toward
 * the sun: p up to ~90 for CS 0.85), and the noise shows as blotches of a cell's size. The
 * fluence ms of the same photons is far less noisy, and the angular factor view/norm (norm: the
 * same tally with p = 1, photons.h) varies slowly in space; so each view becomes
 * ms·B(view)/B(norm), B a binomial blur of LIGHT_VIEW_SMOOTH passes of [1 2 1]/4 per axis on the
 * cells (docs/light.md §10 measured it: 4 passes until session 7, where the stretch-midpoint tally
 * and the wider blur on the sphere of photons.c took over part of the noise and 4 passes showed as
 * a bias of ±20 % at two cells' scale in a close view and ×0.92 from below the castle). Where
 * B(norm) = 0 (no collision near) the view gets ms. */
#define LIGHT_VIEW_SMOOTH 2

/* One pass of [1 2 1]/4 along axis a from src into dst (cells past the faces count as 0). Per cell
 * exactly 0.25·l + 0.5·v + 0.25·r in that order, so the bytes do not depend on the loop layout. */
static void blur_axis(const cu_grid *g, int a, const float *restrict src, float *restrict dst) {
    const int n[3] = {g->nx, g->ny, g->nz};
    const size_t st = a == 0 ? 1 : a == 1 ? (size_t)g->nx : (size_t)g->nx * (size_t)g->ny;
    const size_t outer = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz / (st * (size_t)n[a]);
    const int na = n[a];
    for (size_t o = 0; o < outer; o++) {
        const float *s = src + o * st * (size_t)na;
        float *d = dst + o * st * (size_t)na;
        if (st == 1) {
            d[0] = 0.25f * 0.0f + 0.5f * s[0] + 0.25f * s[1];
            for (int c = 1; c + 1 < na; c++) d[c] = 0.25f * s[c - 1] + 0.5f * s[c] + 0.25f * s[c + 1];
            d[na - 1] = 0.25f * s[na - 2] + 0.5f * s[na - 1] + 0.25f * 0.0f;
            continue;
        }
        for (size_t k = 0; k < st; k++) d[k] = 0.25f * 0.0f + 0.5f * s[k] + 0.25f * s[k + st];
        for (int c = 1; c + 1 < na; c++) {
            const float *sl = s + (size_t)(c - 1) * st, *sc = sl + st, *sr = sc + st;
            float *dc = d + (size_t)c * st;
            for (size_t k = 0; k < st; k++) dc[k] = 0.25f * sl[k] + 0.5f * sc[k] + 0.25f * sr[k];
        }
        const float *sl = s + (size_t)(na - 2) * st, *sc = sl + st;
        float *dc = d + (size_t)(na - 1) * st;
        for (size_t k = 0; k < st; k++) dc[k] = 0.25f * sl[k] + 0.5f * sc[k] + 0.25f * 0.0f;
    }
}

/* LIGHT_VIEW_SMOOTH passes of [1 2 1]/4 along x, y, z (in that order) of src, between the buffers
 * a and b; returns the one that holds the result (src itself when no axis has 2 cells). */
static const float *blur_passes(const cu_grid *g, const float *src, float *a, float *b) {
    const int n[3] = {g->nx, g->ny, g->nz};
    const float *cur = src;
    for (int k = 0; k < LIGHT_VIEW_SMOOTH; k++)
        for (int ax = 0; ax < 3; ax++) {
            if (n[ax] < 2) continue;
            float *dst = cur == a ? b : a;
            blur_axis(g, ax, cur, dst);
            cur = dst;
        }
    return cur;
}

typedef struct smooth_ctx {
    const cu_grid *g;
    const float *ms, *bm;
    float *views;
    float *scratch; /* 2 grids per thread (4 with skin) */
    const float *skin; /* NULL, or per view the cells' ρ·T means (photons.h view_skin) */
    size_t nc;
} smooth_ctx;

static void smooth_view(void *vctx, int v, int thread) {
    const smooth_ctx *c = vctx;
    const size_t nc = c->nc;
    float *x = c->views + (size_t)v * nc;
    float *a = c->scratch + (size_t)thread * 2 * nc, *b = a + nc;
    if (c->skin) { /* B(ρ·T·J)/B(ρ·T): J where the view sees the cloud; no skin near: ms */
        float *sa = c->scratch + (size_t)thread * 4 * nc, *sb = sa + nc, *ta = sb + nc, *tb = ta + nc;
        const float *bv = blur_passes(c->g, x, sa, sb), *bs = blur_passes(c->g, c->skin + (size_t)v * nc, ta, tb);
        for (size_t i = 0; i < nc; i++) {
            float y = bs[i] > 1e-20f ? bv[i] / bs[i] : c->ms[i];
            x[i] = y < LIGHT_TINY ? 0.0f : y;
        }
        return;
    }
    const float *bv = blur_passes(c->g, x, a, b);
    const float *ms = c->ms, *bm = c->bm;
    for (size_t i = 0; i < nc; i++) {
        float y = bm[i] > 0 ? ms[i] * (bv[i] / bm[i]) : ms[i]; /* no collision near: no shape, isotropic */
        x[i] = y < LIGHT_TINY ? 0.0f : y;
    }
}

static cu_status smooth_views(const cu_grid *g, const float *ms, const float *norm, const float *skin, float *views,
                              int nv, int threads, cu_error *err) {
    const size_t nc = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    int nt = threads > 0 ? threads : cu_cpu_count();
    if (nt > nv) nt = nv;
    if (nt < 1) nt = 1;
    /* per thread two grids for the view's passes, and two more for the norm's */
    float *scratch = malloc((size_t)((skin ? 4 : 2) * nt + 2) * nc * sizeof(float));
    if (!scratch) {
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for smoothing the per-view tallies");
        return CU_EXIT_IO;
    }
    float *na = scratch + (size_t)(skin ? 4 : 2) * nt * nc, *nb = na + nc;
    smooth_ctx c = {g, ms, blur_passes(g, norm, na, nb), views, scratch, skin, nc};
    cu_parallel_for(nv, nt, smooth_view, &c);
    free(scratch);
    return 0;
}

/* ---- multiple scattering by photon tracing (beyond the paper, docs/contract.md §3.8, opt-in; photons.h) ----
 * On the grid g (the coarse one from scatter_coarse, or a copy of the voxels), whose `direct` is
 * in out. The orders' powers give the ms lobes' weights as the pattern's energies do in scatter. */
static cu_status scatter_photons(const cu_grid *g, const cu_grid *fine, int mf, const cu_light_params *p, cu_v3 L,
                                 bool ambient, cu_light_field *out, cu_light_timings *tm, cu_error *err) {
    double t0 = cu_wall_seconds();
    int M = p->orders;
    double power[CU_PHOTONS_MAX_ORDERS];
    cu_photons_desc pd = {.grid = g, .direct = out->direct, .sun_dir = L, .phase = p->phase,
                          .birth = ambient ? CU_PHOTONS_FROM_SKY : CU_PHOTONS_FROM_SUN, .sky = p->ambient_sky,
                          .ground = p->ambient_ground, .extinction = p->extinction, .albedo = p->albedo,
                          .orders = M, .photons = p->ms_photons, .threads = p->threads, .seed = ambient ? 0xA4B1u : 0};
    /* an optically thick cloud: the photons fly through the voxels' trilinear density (photons.h) */
    if (fine) {
        float rmax = 0.0f;
        const size_t nf = (size_t)fine->nx * (size_t)fine->ny * (size_t)fine->nz;
        for (size_t i = 0; i < nf; i++)
            if (fine->density[i] > rmax) rmax = fine->density[i];
        if (p->extinction * rmax * fine->voxel > CU_LIGHT_THICK_TAU) pd.medium = fine, pd.medium_f = mf;
    }
    float *vtau = NULL, *vskin = NULL; /* the per-view tallies where each view sees the thick cloud (photons.h) */
    /* delta-M (light.h ms_peak): the sun's photons cross the scaled medium; their first flight is the
     * scaled unscattered light, which `direct` already holds (light_compute_sun) */
    cu_phase scaled = {.model = CU_PHASE_HENYEY_GREENSTEIN};
    double f, pcos, g1 = p->phase ? cu_phase_mean_cosine(p->phase->model, p->phase->g) : 0.0;
    if (!ambient && (f = peak_fraction(p, &pcos)) > 0) {
        double gs;
        cu_light_delta_m(f, p->extinction, p->albedo, p->ms_peak_angle > 0 ? 1.0 : g1, &pd.extinction, &pd.albedo, &gs);
        scaled.g = gs;
        if (p->ms_peak_angle > 0) pd.cut = cos(p->ms_peak_angle * CU_PI / 180.0); /* the rest is p itself below the cut */
        else pd.phase = &scaled;
    }
    const size_t ncell = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    if (!ambient && p->ms_view_count > 0) {
        if (!(out->ms_view = malloc((size_t)p->ms_view_count * ncell * sizeof(float))) ||
            !(out->ms_view_dir = malloc((size_t)p->ms_view_count * sizeof(cu_v3)))) {
            cu_error_set(err, CU_EXIT_IO, "light: out of memory for the per-view tallies");
            return CU_EXIT_IO;
        }
        for (int k = 0; k < p->ms_view_count; k++) out->ms_view_dir[k] = cu_v3_norm(p->ms_views[k]);
        out->ms_view_count = p->ms_view_count;
        out->ms_view_nx = g->nx, out->ms_view_ny = g->ny, out->ms_view_nz = g->nz, out->ms_view_f = 1;
        pd.views = out->ms_view_dir, pd.nviews = p->ms_view_count, pd.view_ms = out->ms_view;
        pd.view_eyes = p->ms_view_eyes;
        if (!(pd.view_norm = malloc(ncell * sizeof(float)))) {
            cu_error_set(err, CU_EXIT_IO, "light: out of memory for the per-view tallies");
            return CU_EXIT_IO;
        }
        if (pd.medium) {
            const cu_grid *m = pd.medium;
            const size_t nvox = (size_t)m->nx * (size_t)m->ny * (size_t)m->nz, nv = (size_t)p->ms_view_count;
            vtau = malloc(nv * nvox * sizeof(float));
            vskin = malloc(nv * ncell * sizeof(float));
            bool ok = vtau && vskin;
            for (size_t k = 0; ok && k < nv; k++) /* the view's optical depth, as the sun's is swept for `direct` */
                ok = !absorb_upstream(m, out->ms_view_dir[k], p->extinction, 1, p->threads, vtau + k * nvox);
            for (size_t i = 0; ok && i < nv * nvox; i++) vtau[i] = flush_exp(vtau[i]); /* τ → T */
            if (!ok) {
                free(vtau), free(vskin), free(pd.view_norm);
                cu_error_set(err, CU_EXIT_IO, "light: out of memory for the per-view tallies");
                return CU_EXIT_IO;
            }
            pd.view_tau = vtau, pd.view_skin = vskin;
        }
    }
    float *fl = !ambient && out->ms_dir ? malloc(3 * ncell * sizeof(float)) : NULL;
    if (!ambient && out->ms_dir && !fl) {
        free(vtau), free(vskin), free(pd.view_norm);
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for the flux tallies");
        return CU_EXIT_IO;
    }
    cu_status st = cu_photons_ms(&pd, out->ms, fl, power, err);
    if (fl && !st) {
        /* P1: L(ω) = (φ + 3F·ω)/(4π), clamped to 3|F| <= φ (L >= 0 everywhere); in-scattered toward
         * ω_o it is (φ + 3<μ>F·ω_o)/(4π) = ms + ms_dir·ω_o. Stored one component after another. */
        double g1 = p->phase ? cu_phase_mean_cosine(p->phase->model, p->phase->g) : 0.0;
        for (size_t i = 0; i < ncell; i++) {
            double a = out->ms[i], fx = fl[3 * i], fy = fl[3 * i + 1], fz = fl[3 * i + 2];
            double fm = sqrt(fx * fx + fy * fy + fz * fz), k = 3.0 * g1;
            if (3.0 * fm > a) k = fm > 0 ? g1 * a / fm : 0.0;
            out->ms_dir[i] = (float)(k * fx);
            out->ms_dir[ncell + i] = (float)(k * fy);
            out->ms_dir[2 * ncell + i] = (float)(k * fz);
        }
    }
    free(fl);
    if (!st && out->ms_view)
        st = smooth_views(g, out->ms, pd.view_norm, vskin, out->ms_view, out->ms_view_count, p->threads, err);
    free(pd.view_norm);
    free(vtau);
    free(vskin);
    if (st || ambient) {
        if (tm) tm->scattering += cu_wall_seconds() - t0;
        return st;
    }
    set_lobes(out, p->phase, power, M);
    if (tm) tm->scattering += cu_wall_seconds() - t0;
    return 0;
}

/* ---- multiple scattering on a coarse grid (beyond the paper, docs/contract.md §3.8, opt-in) ----
 * Cells of f³ voxels (the grid's origin, ceil(n/f) cells a side). The coarse density is the
 * block mean of ρ and the coarse `direct` is chosen so that σs·ρc·direct_c is the block mean of the
 * fine source σs·ρ·direct: the power singly scattered in a block is kept exactly. The pattern and
 * the convolution then run on the coarse cells (voxel size f·h), and ms at every fine voxel centre
 * is the trilinear interpolation of the coarse ms (ms is the smooth, diffuse part of the light). */
/* dst[v] += the trilinear interpolation of the coarse cells' values at fine voxel centre v (cells
 * of f³ voxels; clamped at the grid's faces). */
static void upsample_add_z(const cu_grid *gc, const float *coarse, const cu_grid *g, int f, float *dst, int zlo,
                           int zhi) {
    for (int z = zlo; z < zhi; z++) {
        double uz = (z + 0.5) / f - 0.5;
        int z0 = (int)floor(uz);
        double fz = uz - z0;
        int za = z0 < 0 ? 0 : z0, zb = z0 + 1 >= gc->nz ? gc->nz - 1 : z0 + 1;
        for (int y = 0; y < g->ny; y++) {
            double uy = (y + 0.5) / f - 0.5;
            int y0 = (int)floor(uy);
            double fy = uy - y0;
            int ya = y0 < 0 ? 0 : y0, yb = y0 + 1 >= gc->ny ? gc->ny - 1 : y0 + 1;
            for (int x = 0; x < g->nx; x++) {
                double ux = (x + 0.5) / f - 0.5;
                int x0 = (int)floor(ux);
                double fx = ux - x0;
                int xa = x0 < 0 ? 0 : x0, xb = x0 + 1 >= gc->nx ? gc->nx - 1 : x0 + 1;
                const float *m = coarse;
#define MSC(X, Y, Z) (double)m[cu_grid_index(gc, X, Y, Z)]
                double v0 = (MSC(xa, ya, za) * (1 - fx) + MSC(xb, ya, za) * fx) * (1 - fy) +
                            (MSC(xa, yb, za) * (1 - fx) + MSC(xb, yb, za) * fx) * fy;
                double v1 = (MSC(xa, ya, zb) * (1 - fx) + MSC(xb, ya, zb) * fx) * (1 - fy) +
                            (MSC(xa, yb, zb) * (1 - fx) + MSC(xb, yb, zb) * fx) * fy;
#undef MSC
                float v = (float)(v0 * (1 - fz) + v1 * fz);
                dst[cu_grid_index(g, x, y, z)] += fabsf(v) < LIGHT_TINY ? 0.0f : v; /* ms_dir may be < 0 */
            }
        }
    }
}

static void upsample_add(const cu_grid *gc, const float *coarse, const cu_grid *g, int f, float *dst) {
    upsample_add_z(gc, coarse, g, f, dst, 0, g->nz);
}

/* upsample_add with the fine grid's z slices on threads (each voxel is one item's: the same bytes) */
typedef struct up_add_ctx {
    const cu_grid *gc, *g;
    const float *coarse;
    float *dst;
    int f, per;
} up_add_ctx;

static void up_add_item(void *vctx, int item, int thread) {
    (void)thread;
    const up_add_ctx *u = vctx;
    int z1 = (item + 1) * u->per;
    upsample_add_z(u->gc, u->coarse, u->g, u->f, u->dst, item * u->per, z1 < u->g->nz ? z1 : u->g->nz);
}

static void upsample_add_par(const cu_grid *gc, const float *coarse, const cu_grid *g, int f, float *dst, int threads) {
    up_add_ctx u = {gc, g, coarse, dst, f, 4};
    cu_parallel_for((g->nz + u.per - 1) / u.per, threads, up_add_item, &u);
}

static cu_status scatter_coarse(const cu_grid *g, const cu_light_params *p, cu_v3 L, int f, const float *src,
                                bool ambient, float *dst, cu_light_field *out, cu_light_timings *tm, cu_error *err) {
    cu_grid gc = {.nx = (g->nx + f - 1) / f, .ny = (g->ny + f - 1) / f, .nz = (g->nz + f - 1) / f,
                  .voxel = g->voxel * f};
    memcpy(gc.origin, g->origin, sizeof gc.origin);
    const size_t nc = (size_t)gc.nx * (size_t)gc.ny * (size_t)gc.nz;
    cu_light_field oc = {.nx = gc.nx, .ny = gc.ny, .nz = gc.nz};
    gc.density = calloc(nc, sizeof(float));
    oc.direct = calloc(nc, sizeof(float));
    oc.ms = calloc(nc, sizeof(float));
    const bool dir = !ambient && p->ms_flux && p->ms_photons > 0;
    const size_t nf = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    if (dir) {
        oc.ms_dir = calloc(3 * nc, sizeof(float));
        if (!out->ms_dir) out->ms_dir = calloc(3 * nf, sizeof(float));
    }
    double *sr = calloc(nc, sizeof(double)), *ss = calloc(nc, sizeof(double));
    cu_status st = 0;
    if (!gc.density || !oc.direct || !oc.ms || !sr || !ss || (dir && (!oc.ms_dir || !out->ms_dir))) {
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for the coarse scattering grid");
        st = CU_EXIT_IO;
        goto done;
    }
    for (int z = 0; z < g->nz; z++)
        for (int y = 0; y < g->ny; y++)
            for (int x = 0; x < g->nx; x++) {
                size_t i = cu_grid_index(g, x, y, z);
                float r = g->density[i] > 0 ? g->density[i] : 0.0f;
                size_t c = cu_grid_index(&gc, x / f, y / f, z / f);
                sr[c] += r;
                ss[c] += (double)r * src[i];
            }
    const double inv = 1.0 / ((double)f * f * f);
    for (size_t c = 0; c < nc; c++) {
        gc.density[c] = (float)(sr[c] * inv);
        oc.direct[c] = sr[c] > 0 ? (float)(ss[c] / sr[c]) : 0.0f;
    }
    if (p->ms_photons > 0) st = scatter_photons(&gc, g, f, p, L, ambient, &oc, tm, err);
    else st = scatter(&gc, p, L, p->phase, &oc, tm, err);
    if (st) goto done;
    if (!ambient && oc.ms_view) { /* the per-view tallies stay on the coarse cells (cu_light_view_ms) */
        out->ms_view = oc.ms_view, out->ms_view_dir = oc.ms_view_dir, out->ms_view_count = oc.ms_view_count;
        out->ms_view_nx = gc.nx, out->ms_view_ny = gc.ny, out->ms_view_nz = gc.nz, out->ms_view_f = f;
        oc.ms_view = NULL, oc.ms_view_dir = NULL, oc.ms_view_count = 0;
    }
    if (!ambient) {
        out->ms_lobes = oc.ms_lobes;
        memcpy(out->ms_lobe_g, oc.ms_lobe_g, sizeof oc.ms_lobe_g);
        memcpy(out->ms_lobe_w, oc.ms_lobe_w, sizeof oc.ms_lobe_w);
    }
    double t0 = cu_wall_seconds();
    upsample_add_par(&gc, oc.ms, g, f, dst, p->threads);
    if (dir)
        for (int k = 0; k < 3; k++)
            upsample_add_par(&gc, oc.ms_dir + (size_t)k * nc, g, f, out->ms_dir + (size_t)k * nf, p->threads);
    if (tm) tm->scattering += cu_wall_seconds() - t0;
done:
    free(sr);
    free(ss);
    free(gc.density);
    cu_light_field_free(&oc);
    return st;
}

/* ---- the entry point ----------------------------------------------------------------- */

static int longest_side(const cu_grid *g) {
    return g->nx > g->ny ? (g->nx > g->nz ? g->nx : g->nz) : (g->ny > g->nz ? g->ny : g->nz);
}

/* f of the coarse multiple-scattering grid (cells of f³ voxels; 1 = the voxels themselves) */
static int ms_factor(const cu_grid *g, const cu_light_params *p) {
    int nmax = longest_side(g);
    return p->ms_voxels > 0 && p->ms_voxels < nmax ? (nmax + p->ms_voxels - 1) / p->ms_voxels : 1;
}

static cu_status validate(const cu_grid *g, const cu_light_params *p, cu_error *err) {
    if (!g || !g->density || g->nx < 1 || g->ny < 1 || g->nz < 1 || !(g->voxel > 0) || !isfinite(g->voxel)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: no density grid");
        return CU_EXIT_INPUT;
    }
    if (!p) {
        cu_error_set(err, CU_EXIT_INPUT, "light: no parameters");
        return CU_EXIT_INPUT;
    }
    if (!(p->extinction >= 0) || !isfinite(p->extinction)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: extinction %g must be finite and >= 0", p->extinction);
        return CU_EXIT_INPUT;
    }
    if (!(p->albedo >= 0 && p->albedo <= 1)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: albedo %g must lie in [0, 1]", p->albedo);
        return CU_EXIT_INPUT;
    }
    /* the pattern's smaller limit without photons is a rule across fields, below */
    if (p->orders < 1 || p->orders > CU_PHOTONS_MAX_ORDERS) {
        cu_error_set(err, CU_EXIT_INPUT, "light: orders %d must lie in 1..%d", p->orders, CU_PHOTONS_MAX_ORDERS);
        return CU_EXIT_INPUT;
    }
    if (p->orders > 1 && (p->pattern_radius < 1 || p->pattern_radius > CU_PATTERN_MAX_RADIUS)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: pattern_radius %d must lie in 1..%d", p->pattern_radius,
                     CU_PATTERN_MAX_RADIUS);
        return CU_EXIT_INPUT;
    }
    if (p->orders > 1 && p->pattern_far_radius != 0 &&
        (p->pattern_far_radius < 0 || p->pattern_far_radius > CU_PATTERN_MAX_RADIUS)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: pattern_far_radius %d must be 0 (off) or lie in 1..%d",
                     p->pattern_far_radius, CU_PATTERN_MAX_RADIUS);
        return CU_EXIT_INPUT;
    }
    if (p->absorption != CU_ABSORB_UPSTREAM && p->absorption != CU_ABSORB_EXACT) {
        cu_error_set(err, CU_EXIT_INPUT, "light: unknown absorption mode %d", p->absorption);
        return CU_EXIT_INPUT;
    }
    if (!(p->pattern_density >= 0) || !isfinite(p->pattern_density)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: pattern_density %g must be finite and >= 0", p->pattern_density);
        return CU_EXIT_INPUT;
    }
    double sl = cu_v3_len(p->sun_dir);
    if (!(p->ambient_sky >= 0) || !(p->ambient_ground >= 0) || !isfinite(p->ambient_sky) ||
        !isfinite(p->ambient_ground)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: ambient radiances must be finite and >= 0");
        return CU_EXIT_INPUT;
    }
    if (p->sun_visible && (!(sl > 0) || !isfinite(sl))) {
        cu_error_set(err, CU_EXIT_INPUT, "light: sun direction must be a finite non-zero vector");
        return CU_EXIT_INPUT;
    }
    if (!(p->ms_peak >= 0 && p->ms_peak < 1)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: ms_peak %g must lie in [0, 1)", p->ms_peak);
        return CU_EXIT_INPUT;
    }
    if (!(p->ms_peak_angle >= 0 && p->ms_peak_angle <= 90)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: ms_peak_angle %g must lie in [0, 90] degrees", p->ms_peak_angle);
        return CU_EXIT_INPUT;
    }
    if ((p->ms_peak > 0 || p->ms_peak_angle > 0) && p->ms_photons <= 0) {
        cu_error_set(err, CU_EXIT_INPUT, "light: delta-M scaling (ms_peak, ms_peak_angle) needs ms_photons > 0");
        return CU_EXIT_INPUT;
    }
    if (p->ms_peak > 0 && p->ms_peak_angle > 0) {
        cu_error_set(err, CU_EXIT_INPUT, "light: ms_peak and ms_peak_angle are two ways of the same scaling: one at most");
        return CU_EXIT_INPUT;
    }
    if (p->ms_view_count < 0 || p->ms_view_count > CU_LIGHT_MAX_VIEWS || (p->ms_view_count > 0 && !p->ms_views)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: %d per-view tallies: 0..%d, with their directions", p->ms_view_count,
                     CU_LIGHT_MAX_VIEWS);
        return CU_EXIT_INPUT;
    }
    if (p->ms_view_count > 0 && (p->ms_photons <= 0 || p->ms_peak > 0 || p->ms_peak_angle > 0)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: per-view tallies need ms_photons > 0 and no forward-peak scaling");
        return CU_EXIT_INPUT;
    }
    if (p->ms_photons < 0 || p->ms_photons > CU_PHOTONS_MAX) {
        cu_error_set(err, CU_EXIT_INPUT, "light: ms_photons %d must lie in 0..%d", p->ms_photons, CU_PHOTONS_MAX);
        return CU_EXIT_INPUT;
    }
    /* the bake's rules across orders, photons, the flux term and the photons' grid (scene/scene.h),
     * on the grid this light is computed on */
    int f = ms_factor(g, p), side = (longest_side(g) + f - 1) / f;
    char why[200];
    if (cu_bake_rules_problem(p->orders, p->ms_photons, p->ms_flux, side, why, sizeof why)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: %s", why);
        return CU_EXIT_INPUT;
    }
    return 0;
}

/* ---- ambient light (beyond the paper, docs/contract.md §3.8, opt-in) -----------------------
 * J_amb(x) = (1/4π)∫ L_env(ω)·T(x, ω) dω, the isotropic single scattering of a uniform sky (above)
 * and ground (below) radiance, by a 6-point quadrature: the ± axis directions, each standing for
 * 4π/6 of the sphere, the horizontal four seeing half sky and half ground. Along an axis the
 * upstream sweep's lateral offset is 0, so each τ is exact (Simpson on the trilinear field). */
static cu_status ambient_light(const cu_grid *g, const cu_light_params *p, float *amb) {
    static const double dirs[6][3] = {{0, 1, 0}, {0, -1, 0}, {1, 0, 0}, {-1, 0, 0}, {0, 0, 1}, {0, 0, -1}};
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    float *tau = malloc(n * sizeof(float));
    if (!tau) return CU_EXIT_IO;
    for (int k = 0; k < 6; k++) {
        double Lk = k == 0 ? p->ambient_sky : k == 1 ? p->ambient_ground : 0.5 * (p->ambient_sky + p->ambient_ground);
        if (!(Lk > 0)) continue;
        if (absorb_upstream(g, cu_v3_make(dirs[k][0], dirs[k][1], dirs[k][2]), p->extinction, 1, p->threads, tau)) {
            free(tau);
            return CU_EXIT_IO;
        }
        const float w = (float)(Lk / 6.0);
        for (size_t i = 0; i < n; i++) amb[i] += w * flush_exp(tau[i]);
    }
    for (size_t i = 0; i < n; i++)
        if (amb[i] < LIGHT_TINY) amb[i] = 0.0f; /* no subnormals downstream (as direct and ms) */
    free(tau);
    return 0;
}

static cu_status light_compute_sun(const cu_grid *g, const cu_light_params *p, cu_light_field *out,
                                   cu_light_timings *timings, cu_error *err);

/* One ambient field of the split (light.h ambient_split): a sky of radiance `sky` and a ground of
 * radiance `ground` (one of them 1, the other 0), single scattering and, with photons, the further
 * orders, into a new array *dst. */
static cu_status ambient_part(const cu_grid *g, const cu_light_params *p, double sky, double ground, float **dst,
                              cu_light_field *out, cu_light_timings *timings, cu_error *err) {
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    cu_light_params q = *p;
    q.ambient_sky = sky;
    q.ambient_ground = ground;
    double t0 = cu_wall_seconds();
    if (!(*dst = calloc(n, sizeof(float))) || ambient_light(g, &q, *dst)) {
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for the ambient light");
        return CU_EXIT_IO;
    }
    if (timings) timings->absorption += cu_wall_seconds() - t0;
    if (p->ms_photons > 0 && p->orders >= 2 && p->albedo > 0)
        return scatter_coarse(g, &q, cu_v3_make(0, 1, 0), ms_factor(g, &q), *dst, true, *dst, out, timings, err);
    return 0;
}

/* Every input of the ambient parts (ambient_light, ambient_part, the sky photons of scatter_coarse):
 * the grid's size, the medium, the phase function, the photons and their grid, the radiances. */
static void ambient_inputs(const cu_grid *g, const cu_light_params *p, double in[16]) {
    memset(in, 0, 16 * sizeof(double));
    in[0] = 1; /* set */
    in[1] = g->nx, in[2] = g->ny, in[3] = g->nz, in[4] = g->voxel;
    in[5] = p->extinction, in[6] = p->albedo, in[7] = p->orders, in[8] = p->ms_photons, in[9] = ms_factor(g, p);
    in[10] = p->phase ? 1 + p->phase->model : 0, in[11] = p->phase ? p->phase->g : 0;
    in[12] = p->phase ? p->phase->table_size : 0;
    /* split: the parts are per unit radiance, whatever the radiances say */
    in[13] = p->ambient_split ? 0 : p->ambient_sky, in[14] = p->ambient_split ? 0 : p->ambient_ground;
    in[15] = p->ambient_split;
}

static float *dup_floats(const float *src, size_t n) {
    float *d = src ? malloc(n * sizeof(float)) : NULL;
    if (d) memcpy(d, src, n * sizeof(float));
    return d;
}

/* The ambient parts of p->ambient_from into out, when they came from the same inputs: true if so
 * (*st: 0, or CU_EXIT_IO when a copy found no memory). */
static bool ambient_reuse(const cu_grid *g, const cu_light_params *p, cu_light_field *out, cu_status *st,
                          cu_error *err) {
    const cu_light_field *f = p->ambient_from;
    *st = 0;
    if (!f || f->nx != g->nx || f->ny != g->ny || f->nz != g->nz) return false;
    for (int i = 0; i < 16; i++)
        if (f->ambient_in[i] != out->ambient_in[i]) return false;
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    out->ambient = dup_floats(f->ambient, n);
    out->ambient_sky_unit = dup_floats(f->ambient_sky_unit, n);
    out->ambient_ground_unit = dup_floats(f->ambient_ground_unit, n);
    if ((f->ambient && !out->ambient) || (f->ambient_sky_unit && !out->ambient_sky_unit) ||
        (f->ambient_ground_unit && !out->ambient_ground_unit)) {
        cu_light_field_free(out);
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for the ambient light");
        *st = CU_EXIT_IO;
    }
    return true;
}

cu_status cu_light_compute(const cu_grid *g, const cu_light_params *p, cu_light_field *out,
                           cu_light_timings *timings, cu_error *err) {
    cu_status st = light_compute_sun(g, p, out, timings, err);
    if (st) return st;
    ambient_inputs(g, p, out->ambient_in);
    if (ambient_reuse(g, p, out, &st, err)) return st;
    if (!st && p->ambient_split && p->extinction > 0) {
        st = ambient_part(g, p, 1.0, 0.0, &out->ambient_sky_unit, out, timings, err);
        if (!st) st = ambient_part(g, p, 0.0, 1.0, &out->ambient_ground_unit, out, timings, err);
        if (st) cu_light_field_free(out);
        return st;
    }
    if (p->ambient_split) return st;
    if (st || !(p->ambient_sky > 0 || p->ambient_ground > 0) || !(p->extinction > 0)) return st;
    double t0 = cu_wall_seconds();
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    out->ambient = calloc(n, sizeof(float));
    if (!out->ambient || ambient_light(g, p, out->ambient)) {
        cu_light_field_free(out);
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for the ambient light");
        return CU_EXIT_IO;
    }
    if (timings) timings->absorption += cu_wall_seconds() - t0;
    /* With photons, the ambient light's further orders too (the pattern has none for it): photons
     * from the sky and ground hemispheres (CU_PHOTONS_FROM_SKY; they need no source field). */
    if (p->ms_photons > 0 && p->orders >= 2 && p->albedo > 0) {
        st = scatter_coarse(g, p, cu_v3_make(0, 1, 0), ms_factor(g, p), out->ambient, true, out->ambient, out, timings, err);
        if (st) cu_light_field_free(out);
    }
    return st;
}

static cu_status light_compute_sun(const cu_grid *g, const cu_light_params *p, cu_light_field *out,
                                   cu_light_timings *timings, cu_error *err) {
    memset(out, 0, sizeof *out);
    if (timings) memset(timings, 0, sizeof *timings);
    cu_status st = validate(g, p, err);
    if (st) return st;
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    out->direct = calloc(n, sizeof(float));
    out->ms = calloc(n, sizeof(float));
    if (!out->direct || !out->ms) {
        cu_light_field_free(out);
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for a %dx%dx%d light field", g->nx, g->ny, g->nz);
        return CU_EXIT_IO;
    }
    out->nx = g->nx;
    out->ny = g->ny;
    out->nz = g->nz;
    if (!p->sun_visible) return 0; /* no direct light, no scattered light */

    cu_v3 L = cu_v3_norm(p->sun_dir);
    double t0 = cu_wall_seconds();
    /* τ goes into `direct` first, then becomes exp(−τ) in place. */
    if (p->absorption == CU_ABSORB_EXACT) {
        if (absorb_exact(g, L, p->extinction, p->threads, out->direct)) {
            cu_light_field_free(out);
            cu_error_set(err, CU_EXIT_IO, "light: out of memory for the exact absorption");
            return CU_EXIT_IO;
        }
    } else if (absorb_upstream(g, L, p->extinction, p->upstream_interp == CU_UPSTREAM_BILINEAR ? 0 : 1, p->threads,
                               out->direct)) {
        cu_light_field_free(out);
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for the absorption sweep");
        return CU_EXIT_IO;
    }
    /* delta-M (light.h ms_peak): the peak's share of the scattering travels with the direct light */
    float kd = 1.0f;
    if ((p->ms_peak > 0 || p->ms_peak_angle > 0) && p->ms_photons > 0 && p->orders >= 2 && p->albedo > 0 &&
        p->extinction > 0) {
        double pcos, f = peak_fraction(p, &pcos), g1 = p->phase ? cu_phase_mean_cosine(p->phase->model, p->phase->g) : 0.0;
        double se = 1.0 - p->albedo * f;
        if (f > 0 && se < 1.0) {
            kd = (float)se;
            if (!(out->ms_peak = calloc(n, sizeof(float)))) {
                cu_light_field_free(out);
                cu_error_set(err, CU_EXIT_IO, "light: out of memory for the forward peak");
                return CU_EXIT_IO;
            }
            out->ms_peak_g = g1 * pcos;
        }
    }
    exp_ctx ec = {out->direct, n, 65536, kd, out->ms_peak};
    cu_parallel_for((int)((n + ec.per - 1) / ec.per), p->threads, exp_chunk, &ec);
    if (timings) timings->absorption = cu_wall_seconds() - t0;

    if (p->orders < 2 || p->albedo <= 0 || p->extinction <= 0) return 0;
    int f = ms_factor(g, p);
    if (f > 1 || p->ms_photons > 0) {
        st = scatter_coarse(g, p, L, f, out->direct, false, out->ms, out, timings, err);
        if (st) cu_light_field_free(out);
        return st;
    }
    st = scatter(g, p, L, p->phase, out, timings, err);
    if (st) {
        cu_light_field_free(out);
        return st;
    }
    return 0;
}

double cu_light_ms_phase(const cu_light_field *f, double mu) {
    if (!f || f->ms_lobes <= 0 || f->ms_lobes > CU_LIGHT_MS_LOBES) return 1.0;
    double v = 0;
    for (int k = 0; k < f->ms_lobes; k++)
        v += f->ms_lobe_w[k] * cu_phase_eval_exact(CU_PHASE_HENYEY_GREENSTEIN, f->ms_lobe_g[k], mu);
    return v;
}

int cu_light_view_find(const cu_light_field *f, cu_v3 o) {
    int best = -1;
    double bd = cos(1.5 * CU_PI / 180.0);
    for (int k = 0; f && f->ms_view && k < f->ms_view_count; k++) {
        double d = cu_v3_dot(f->ms_view_dir[k], o);
        if (d >= bd) bd = d, best = k;
    }
    return best;
}

/* One axis of the trilinear interpolation from cells of f voxels: per voxel i the two cells and the
 * weight of the second, as upsample_add computes them. */
static void view_axis(int n, int nc, int f, int *a, int *b, double *w) {
    for (int i = 0; i < n; i++) {
        double u = (i + 0.5) / f - 0.5;
        int i0 = (int)floor(u);
        w[i] = u - i0;
        a[i] = i0 < 0 ? 0 : i0;
        b[i] = i0 + 1 >= nc ? nc - 1 : i0 + 1;
    }
}

/* One z slice of cu_light_view_ms: the tables of view_axis, a coarse row's scratch cr. */
typedef struct view_ms_ctx {
    const cu_light_field *f;
    const float *src;
    float *dst;
    const int *xa, *xb, *ya, *yb, *za, *zb;
    const double *wx, *wy, *wz;
    double *cr; /* per thread ms_view_nx doubles */
} view_ms_ctx;

static void view_ms_slice(void *vctx, int z, int thread) {
    const view_ms_ctx *c = vctx;
    const cu_light_field *f = c->f;
    const float *src = c->src;
    float *dst = c->dst;
    const int sx = f->ms_view_nx, sxy = f->ms_view_nx * f->ms_view_ny;
    const int *xa = c->xa, *xb = c->xb, *ya = c->ya, *yb = c->yb, *za = c->za, *zb = c->zb;
    const double *wx = c->wx, *wy = c->wy, *wz = c->wz;
    double *cr = c->cr + (size_t)thread * (size_t)sx; /* the coarse row blended in y and z */
    for (int y = 0; y < f->ny; y++) {
        size_t row = (size_t)f->nx * ((size_t)y + (size_t)f->ny * (size_t)z);
        const double fy = wy[y], fz = wz[z];
        const float *s00 = src + (size_t)ya[y] * sx + (size_t)za[z] * sxy, *s10 = src + (size_t)yb[y] * sx + (size_t)za[z] * sxy;
        const float *s01 = src + (size_t)ya[y] * sx + (size_t)zb[z] * sxy, *s11 = src + (size_t)yb[y] * sx + (size_t)zb[z] * sxy;
        bool any = false;
        for (int x = 0; x < f->nx && !any; x++) any = f->ms[row + (size_t)x] != 0.0f;
        if (!any) {
            memset(dst + row, 0, (size_t)f->nx * sizeof(float));
            continue;
        }
        for (int i = 0; i < sx; i++)
            cr[i] = ((double)s00[i] * (1 - fy) + (double)s10[i] * fy) * (1 - fz) +
                    ((double)s01[i] * (1 - fy) + (double)s11[i] * fy) * fz;
        for (int x = 0; x < f->nx; x++) {
            if (!(f->ms[row + (size_t)x] != 0.0f)) {
                dst[row + (size_t)x] = 0.0f;
                continue;
            }
            const double fx = wx[x];
            float v = (float)(cr[xa[x]] * (1 - fx) + cr[xb[x]] * fx);
            dst[row + (size_t)x] = 0.0f + (fabsf(v) < LIGHT_TINY ? 0.0f : v);
        }
    }
}

void cu_light_view_ms(const cu_light_field *f, int k, float *dst) { cu_light_view_ms_threads(f, k, dst, 1); }

void cu_light_view_ms_threads(const cu_light_field *f, int k, float *dst, int threads) {
    const size_t n = (size_t)f->nx * (size_t)f->ny * (size_t)f->nz;
    const size_t nc = (size_t)f->ms_view_nx * (size_t)f->ms_view_ny * (size_t)f->ms_view_nz;
    const float *src = f->ms_view + (size_t)k * nc;
    if (f->ms_view_f <= 1) {
        memcpy(dst, src, n * sizeof(float));
        return;
    }
    /* trilinear as upsample_add (the same weights), separably: per voxel row the four coarse rows
     * it lies between are blended once (bilinear in y, z), then each voxel is one blend in x; only
     * where ms is not 0 (elsewhere every tally is 0 too: a cell with a view's light has had
     * photons, so it has ms). z slices on threads: each voxel is one item's, the same bytes. */
    const int F = f->ms_view_f, sx = f->ms_view_nx;
    int nt = threads > 0 ? threads : cu_cpu_count();
    if (nt > f->nz) nt = f->nz;
    if (nt > 256) nt = 256;
    if (nt < 1) nt = 1;
    int *ia = malloc(sizeof(int) * (size_t)(f->nx + f->ny + f->nz) * 2);
    double *wt = malloc(sizeof(double) * ((size_t)(f->nx + f->ny + f->nz) + (size_t)sx * (size_t)nt));
    if (!ia || !wt) { /* no room for the tables: the plain upsampling */
        free(ia);
        free(wt);
        memset(dst, 0, n * sizeof(float));
        cu_grid gc = {.nx = f->ms_view_nx, .ny = f->ms_view_ny, .nz = f->ms_view_nz};
        cu_grid g = {.nx = f->nx, .ny = f->ny, .nz = f->nz};
        upsample_add(&gc, src, &g, F, dst);
        return;
    }
    int *xa = ia, *xb = xa + f->nx, *ya = xb + f->nx, *yb = ya + f->ny, *za = yb + f->ny, *zb = za + f->nz;
    double *wx = wt, *wy = wx + f->nx, *wz = wy + f->ny;
    view_axis(f->nx, f->ms_view_nx, F, xa, xb, wx);
    view_axis(f->ny, f->ms_view_ny, F, ya, yb, wy);
    view_axis(f->nz, f->ms_view_nz, F, za, zb, wz);
    view_ms_ctx c = {f, src, dst, xa, xb, ya, yb, za, zb, wx, wy, wz, wz + f->nz};
    cu_parallel_for(f->nz, nt, view_ms_slice, &c);
    free(ia);
    free(wt);
}

void cu_light_field_keep_ambient(cu_light_field *f) {
    if (!f) return;
    cu_light_field keep = {.nx = f->nx, .ny = f->ny, .nz = f->nz, .ambient = f->ambient,
                           .ambient_sky_unit = f->ambient_sky_unit, .ambient_ground_unit = f->ambient_ground_unit};
    memcpy(keep.ambient_in, f->ambient_in, sizeof keep.ambient_in);
    f->ambient = f->ambient_sky_unit = f->ambient_ground_unit = NULL;
    cu_light_field_free(f);
    *f = keep;
}

void cu_light_field_free(cu_light_field *f) {
    if (!f) return;
    free(f->ms_view);
    free(f->ms_view_dir);
    f->ms_view = NULL;
    f->ms_view_dir = NULL;
    f->ms_view_count = 0;
    free(f->direct);
    free(f->ms);
    free(f->ambient);
    free(f->ambient_sky_unit);
    free(f->ambient_ground_unit);
    free(f->ms_dir);
    f->ms_dir = NULL;
    free(f->ms_peak);
    f->ms_peak = NULL;
    f->ms_peak_g = 0;
    f->direct = NULL;
    f->ms = NULL;
    f->ambient = NULL;
    f->ambient_sky_unit = f->ambient_ground_unit = NULL;
    f->nx = f->ny = f->nz = 0;
    f->ms_lobes = 0;
    memset(f->ambient_in, 0, sizeof f->ambient_in);
}
