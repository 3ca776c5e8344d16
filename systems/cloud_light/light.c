/* light.c — light transport inside a voxel cloud: absorption and multiple scattering
 * (paper §5.1 absorption, §5.2 scattering; SPEC §3; the contract is light.h).
 *
 * Absorption, fast mode (the paper's recursion): sweep the grid slice by slice along the sun's
 * dominant axis a, starting on the sun's side. The point one slice upstream of a voxel centre,
 * x + (h/|L_a|)·L, lies in the previous slice at a fractional offset that is the same for every
 * voxel, so τ(v) = bilinear τ at that point + ∫σt over the step of length h/|L_a| (Simpson with the
 * trilinear density at the step's midpoint: exact, because the step lies inside one cell of the
 * voxel-centre lattice). The only error of the mode is the bilinear interpolation of τ itself.
 * Within a slice every voxel is independent (parallel over rows). Cells outside the grid count as
 * τ = 0 and ρ = 0 (a ray that leaves the box toward the sun never re-enters it).
 * Absorption, exact mode (the reference): per voxel, march toward the sun through the trilinear
 * density field, splitting the ray where it crosses a plane of voxel centres; inside each piece
 * the trilinear field is a cubic in the ray parameter, so Simpson's rule on the piece is exact and
 * the whole τ is exact up to rounding. It stops once τ > 200 (exp(−τ) is 0 in float long before).
 * Scattering: the reference pattern (pattern.c) computed once per call, then ms = h·(weight ⊛ S)
 * with S = σs·exp(−τ), gathered per target row so it vectorises and needs no locking; only voxels
 * within one cell of a non-empty voxel get ms (the only ones a trilinear ray sample with σs > 0
 * ever reads).
 * Denormals: exp(−τ) below 1e-30 is flushed to 0 and so are S and ms, so an optically enormous
 * cloud (τ ~ 1e4) costs no more than a thin one.
 * Determinism: every output value is computed from inputs in a fixed order by one item, so the
 * result is byte-identical for any thread count.
 */
#include "cloud_light/light.h"

#include <stdlib.h>
#include <string.h>

#include "cloud_light/pattern.h"
#include "core/util.h"

#define LIGHT_TINY 1e-30f
#define LIGHT_EXACT_TAU_STOP 200.0

static float flush_exp(float tau) {
    if (!(tau < 69.0f)) return 0.0f; /* exp(−69) ≈ 1e-30; also catches NaN */
    float e = expf(-tau);
    return e < LIGHT_TINY ? 0.0f : e;
}

/* ---- absorption, upstream mode ---------------------------------------------------------- */

typedef struct up_ctx {
    const cu_grid *g;
    float *tau;
    int n[3];
    size_t st[3];
    int a, b, c;      /* dominant axis and the other two */
    int k, up;        /* current slice along a, upstream slice (−1 / n_a: outside) */
    int fb, fc;       /* integer part of the upstream offset along b and c */
    float w[4];       /* bilinear weights (b0c0, b1c0, b0c1, b1c1) of the upstream point */
    int mb, mc;       /* integer part of the segment midpoint's offset (half the upstream one) */
    float wm[4];      /* its bilinear weights, in both slices */
    float step;       /* β·h/|L_a|: optical depth per unit density over one step */
    int cubic;        /* interpolate τ with clamped Catmull-Rom instead of bilinear */
    float bw[4], cw[4]; /* its weights along b and c */
} up_ctx;

static void up_row(void *vctx, int ic, int thread) {
    (void)thread;
    const up_ctx *u = vctx;
    const float *rho = u->g->density;
    const size_t sb = u->st[u->b], sc = u->st[u->c];
    const size_t kbase = (size_t)u->k * u->st[u->a];
    const size_t base = kbase + (size_t)ic * sc;
    const int nb = u->n[u->b], nc = u->n[u->c];
    /* Upstream slice outside the grid: its τ and ρ are 0 (the ray has left the box). */
    const int have_up = u->up >= 0 && u->up < u->n[u->a];
    const size_t ubase = have_up ? (size_t)u->up * u->st[u->a] : 0;
    const float sixth = u->step / 6.0f;
    for (int ib = 0; ib < nb; ib++) {
        size_t v = base + (size_t)ib * sb;
        float t = 0.0f, r = 0.0f, m = 0.0f;
        if (have_up) {
            if (u->cubic) {
                /* Catmull-Rom in b and c, clamped to the range of the four nearest values so it
                 * never over- or undershoots (a shadow edge stays monotone, τ stays >= 0). */
                float lo = INFINITY, hi = -INFINITY;
                for (int qc = 0; qc < 4; qc++) {
                    int jc = ic + u->fc - 1 + qc;
                    if (jc < 0 || jc >= nc) {
                        if (qc == 1 || qc == 2) lo = fminf(lo, 0.0f), hi = fmaxf(hi, 0.0f);
                        continue;
                    }
                    float rowsum = 0.0f;
                    for (int qb = 0; qb < 4; qb++) {
                        int jb = ib + u->fb - 1 + qb;
                        float tv = 0.0f;
                        if (jb >= 0 && jb < nb) tv = u->tau[ubase + (size_t)jb * sb + (size_t)jc * sc];
                        if ((qb == 1 || qb == 2) && (qc == 1 || qc == 2)) lo = fminf(lo, tv), hi = fmaxf(hi, tv);
                        rowsum += u->bw[qb] * tv;
                    }
                    t += u->cw[qc] * rowsum;
                }
                t = fminf(fmaxf(t, lo), hi);
            }
            for (int q = 0; q < 4; q++) {
                int jb = ib + u->fb + (q & 1), jc = ic + u->fc + (q >> 1);
                if (jb < 0 || jc < 0 || jb >= nb || jc >= nc || u->w[q] == 0.0f) continue;
                size_t s = ubase + (size_t)jb * sb + (size_t)jc * sc;
                if (!u->cubic) t += u->w[q] * u->tau[s];
                r += u->w[q] * (rho[s] > 0 ? rho[s] : 0.0f);
            }
        }
        for (int q = 0; q < 4; q++) {
            int jb = ib + u->mb + (q & 1), jc = ic + u->mc + (q >> 1);
            if (jb < 0 || jc < 0 || jb >= nb || jc >= nc || u->wm[q] == 0.0f) continue;
            size_t o = (size_t)jb * sb + (size_t)jc * sc;
            float r0 = rho[kbase + o], r1 = have_up ? rho[ubase + o] : 0.0f;
            m += u->wm[q] * 0.5f * ((r0 > 0 ? r0 : 0.0f) + (r1 > 0 ? r1 : 0.0f));
        }
        float rv = rho[v] > 0 ? rho[v] : 0.0f;
        /* Simpson on the step: the step lies in one cell of the centre lattice, where the
         * trilinear density is a cubic along it, so this part is exact. */
        u->tau[v] = t + sixth * (rv + 4.0f * m + r);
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

static void absorb_upstream(const cu_grid *g, cu_v3 L, double beta, int cubic, int threads, float *tau) {
    up_ctx u;
    memset(&u, 0, sizeof u);
    u.cubic = cubic;
    u.g = g;
    u.tau = tau;
    u.n[0] = g->nx;
    u.n[1] = g->ny;
    u.n[2] = g->nz;
    u.st[0] = 1;
    u.st[1] = (size_t)g->nx;
    u.st[2] = (size_t)g->nx * (size_t)g->ny;
    double l[3] = {L.x, L.y, L.z};
    u.a = fabs(l[0]) >= fabs(l[1]) ? (fabs(l[0]) >= fabs(l[2]) ? 0 : 2) : (fabs(l[1]) >= fabs(l[2]) ? 1 : 2);
    u.b = u.a == 0 ? 1 : 0;
    u.c = u.a == 2 ? 1 : 2;
    double la = fabs(l[u.a]);
    double ob = l[u.b] / la, oc = l[u.c] / la;
    double fb = floor(ob), fc = floor(oc);
    double tb = ob - fb, tc = oc - fc;
    u.fb = (int)fb;
    u.fc = (int)fc;
    u.w[0] = (float)((1 - tb) * (1 - tc));
    u.w[1] = (float)(tb * (1 - tc));
    u.w[2] = (float)((1 - tb) * tc);
    u.w[3] = (float)(tb * tc);
    catmull_rom(tb, u.bw);
    catmull_rom(tc, u.cw);
    double mbh = floor(0.5 * ob), mch = floor(0.5 * oc);
    double sb = 0.5 * ob - mbh, sc = 0.5 * oc - mch;
    u.mb = (int)mbh;
    u.mc = (int)mch;
    u.wm[0] = (float)((1 - sb) * (1 - sc));
    u.wm[1] = (float)(sb * (1 - sc));
    u.wm[2] = (float)((1 - sb) * sc);
    u.wm[3] = (float)(sb * sc);
    u.step = (float)(beta * g->voxel / la);
    int na = u.n[u.a];
    int nc = u.n[u.c];
    /* Thread start-up costs more than a small slice; below ~4k cells a slice runs inline. */
    int slice_threads = (size_t)u.n[u.b] * (size_t)nc >= 4096 ? threads : 1;
    for (int s = 0; s < na; s++) {
        u.k = l[u.a] > 0 ? na - 1 - s : s;
        u.up = l[u.a] > 0 ? u.k + 1 : u.k - 1;
        cu_parallel_for(nc, slice_threads, up_row, &u);
    }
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
        double fm = tri_density(g, x + e->l[0] * tm, y + e->l[1] * tm, z + e->l[2] * tm);
        double f1 = tri_density(g, x + e->l[0] * t1, y + e->l[1] * t1, z + e->l[2] * t1);
        acc += (t1 - t0) * (f0 + 4.0 * fm + f1) / 6.0;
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

static void absorb_exact(const cu_grid *g, cu_v3 L, double beta, int threads, float *tau) {
    ex_ctx e = {g, {L.x, L.y, L.z}, beta, tau};
    cu_parallel_for(g->nz, threads, ex_slice, &e);
}

/* ---- exp(−τ), in place ---------------------------------------------------------------- */

typedef struct exp_ctx {
    float *v;
    size_t n, per;
} exp_ctx;

static void exp_chunk(void *vctx, int item, int thread) {
    (void)thread;
    const exp_ctx *c = vctx;
    size_t i0 = (size_t)item * c->per, i1 = i0 + c->per;
    if (i1 > c->n) i1 = c->n;
    for (size_t i = i0; i < i1; i++) c->v[i] = flush_exp(c->v[i]);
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
} conv_ctx;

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
                const float *s = src - dx;
                for (int x = a; x <= b; x++) acc[x] += w * s[x];
            }
        }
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
    double t0 = cu_now();
    cu_pattern pat;
    cu_pattern_desc pd = {L, phase, p->extinction * rho_bar * g->voxel, p->albedo, p->pattern_radius, p->orders,
                          p->pattern_photons, p->threads, 0};
    cu_status st = cu_pattern_make(&pd, &pat, err);
    if (st) return st;
    double t1 = cu_now();
    if (tm) tm->pattern = t1 - t0;

    float *S = malloc(n * sizeof(float));
    size_t rows = (size_t)g->ny * (size_t)g->nz;
    int *ext = malloc(4 * rows * sizeof(int));
    int *grp = malloc(((size_t)pat.count + 1) * sizeof(int));
    if (!S || !ext || !grp) {
        free(S);
        free(ext);
        free(grp);
        cu_pattern_free(&pat);
        cu_error_set(err, CU_EXIT_IO, "light: out of memory for the scattering buffers");
        return CU_EXIT_IO;
    }
    const float ss = (float)(p->extinction * p->albedo);
    for (size_t i = 0; i < n; i++) {
        float r = g->density[i] > 0 ? g->density[i] : 0.0f;
        float v = ss * r * out->direct[i];
        S[i] = v < LIGHT_TINY ? 0.0f : v;
    }
    row_extents(g, S, ext, ext + rows);
    row_extents(g, g->density, ext + 2 * rows, ext + 3 * rows);
    int ngrp = 0;
    for (int i = 0; i < pat.count; i++)
        if (i == 0 || pat.offset[3 * i + 1] != pat.offset[3 * i - 2] || pat.offset[3 * i + 2] != pat.offset[3 * i - 1])
            grp[ngrp++] = i;
    grp[ngrp] = pat.count;
    conv_ctx cc = {g, &pat, S, ext, ext + rows, ext + 2 * rows, ext + 3 * rows, grp, ngrp, out->ms};
    cu_parallel_for(g->nz, p->threads, conv_slice, &cc);
    if (tm) tm->scattering = cu_now() - t1;
    free(S);
    free(ext);
    free(grp);
    cu_pattern_free(&pat);
    return 0;
}

/* ---- the entry point ----------------------------------------------------------------- */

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
    if (p->orders < 1 || p->orders > CU_PATTERN_MAX_ORDERS) {
        cu_error_set(err, CU_EXIT_INPUT, "light: orders %d must lie in 1..%d", p->orders, CU_PATTERN_MAX_ORDERS);
        return CU_EXIT_INPUT;
    }
    if (p->orders > 1 && (p->pattern_radius < 1 || p->pattern_radius > CU_PATTERN_MAX_RADIUS)) {
        cu_error_set(err, CU_EXIT_INPUT, "light: pattern_radius %d must lie in 1..%d", p->pattern_radius,
                     CU_PATTERN_MAX_RADIUS);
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
    if (p->sun_visible && (!(sl > 0) || !isfinite(sl))) {
        cu_error_set(err, CU_EXIT_INPUT, "light: sun direction must be a finite non-zero vector");
        return CU_EXIT_INPUT;
    }
    return 0;
}

cu_status cu_light_compute(const cu_grid *g, const cu_light_params *p, cu_light_field *out,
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
    double t0 = cu_now();
    /* τ goes into `direct` first, then becomes exp(−τ) in place. */
    if (p->absorption == CU_ABSORB_EXACT)
        absorb_exact(g, L, p->extinction, p->threads, out->direct);
    else
        absorb_upstream(g, L, p->extinction, p->upstream_interp == CU_UPSTREAM_BILINEAR ? 0 : 1, p->threads,
                        out->direct);
    exp_ctx ec = {out->direct, n, 65536};
    cu_parallel_for((int)((n + ec.per - 1) / ec.per), p->threads, exp_chunk, &ec);
    if (timings) timings->absorption = cu_now() - t0;

    if (p->orders < 2 || p->albedo <= 0 || p->extinction <= 0) return 0;
    st = scatter(g, p, L, p->phase, out, timings, err);
    if (st) {
        cu_light_field_free(out);
        return st;
    }
    return 0;
}

void cu_light_field_free(cu_light_field *f) {
    if (!f) return;
    free(f->direct);
    free(f->ms);
    f->direct = NULL;
    f->ms = NULL;
    f->nx = f->ny = f->nz = 0;
}
