/* photons.c — multiple scattering by photon tracing through the cloud (photons.h has the method). */
#include "cloud_light/photons.h"

#include <stdlib.h>
#include <string.h>

#include "core/rng.h"
#include "core/util.h"

#define PH_DEFAULT_SEED 0x9E3779B9u
#define PH_MAX_CHUNKS 64
#define PH_CHUNK_PHOTONS 2048
#define PH_TALLY_BUDGET ((size_t)64 << 20) /* bytes of per-chunk tallies at most */

typedef struct ph_ctx {
    const cu_photons_desc *d;
    int nx, ny, nz;
    size_t ncell;
    const double *cdf;   /* ncell + 1 entries, cdf[0] = 0, cdf[ncell] = 1 */
    const float *sig;    /* σt·h per cell (optical depth of one cell side) */
    double w0;           /* P / N: power per photon (field: already scattered; outside: entering) */
    double p_sky;        /* CU_PHOTONS_FROM_SKY: the share of the photons from the sky hemisphere */
    int chunks;
    double **tally;      /* per chunk: Σ w·ℓ (in cells) per cell */
    double **ftally;     /* per chunk: Σ w·ℓ·dir per cell (3 per cell), or NULL */
    double *opow;        /* per chunk: (M − 1) order powers */
    float **vtally;      /* per chunk: Σ w·ℓ·p(μ_k) per cell and view ([cell·(nviews + 1) + k], k = nviews: p = 1),
                            or NULL */
    const float *ptab;   /* p over μ ∈ [−1, 1] at PH_PTAB + 1 points, nearest entry (per-view tallies) */
    const float *vtab[CU_PHOTONS_MAX_VIEWS]; /* per view: ptab, or p blurred by that view's angle (ph_blur) */
    const float *vdir;   /* the views' directions, x[nviews] y[nviews] z[nviews] */
    const float *veye;   /* NULL, or the observers' positions in cells from the grid's corner, the same layout */
    /* desc.medium: the voxels' trilinear density, and per cell the majorant's optical depth per cell
     * side (β·max ρ·h over the voxels within one voxel of the cell); else NULL */
    const cu_grid *med;
    int mf;
    const float *maj;
    const float *vtau;   /* desc.view_tau, or NULL */
    size_t nvox;         /* the medium's voxels */
} ph_ctx;

#define PH_PTAB 8192
/* Per-view tallies away from the sun tally with the phase function's forward peak blurred (ph_blur;
 * docs/light.md §10 measured the widths): the tally toward a view is dominated by the rare photons
 * that fly within a few degrees of it (p reaches 80–90 there), and where the light field is smooth
 * in angle (every view but those toward the sun) a blurred peak has the same mean and far less
 * variance. */
#define PH_BLUR_LEVELS 4   /* blurred tables: widths PH_BLUR_MAX·i/PH_BLUR_LEVELS, i = 1..PH_BLUR_TABLES */
#define PH_BLUR_MAX 15.0   /* degrees: the Gaussian's width for views 90°–120° from the sunlight's direction */
#define PH_BLUR_BACK 35.0  /* degrees: the width for views 150° or more from it (the sun's side: diffuse back light) */
#define PH_BLUR_BACK_FROM 120.0 /* degrees: the width grows from PH_BLUR_MAX here ... */
#define PH_BLUR_BACK_AT 150.0   /* ... to PH_BLUR_BACK here */
#define PH_BLUR_STEP (PH_BLUR_MAX / PH_BLUR_LEVELS)
#define PH_BLUR_TABLES 12  /* at least PH_BLUR_BACK / PH_BLUR_STEP */
#define PH_BLUR_FROM 30.0  /* degrees: views closer to it tally with p itself (the light there is peaked too) */
#define PH_BLUR_CUT 20.0   /* degrees: only the peak above p(20°) is blurred, the smooth rest is kept exactly */
#define PH_VIEW_CHUNKS 4 /* chunks at most with per-view tallies */
/* Optically thick cells (docs/light.md §10 "Optically thick clouds"): a photon that has had its M
 * scatterings keeps going, up to PH_THICK_ORDERS scatterings, while it scatters in a cell of optical
 * depth above PH_THICK_TAU (per cell side); the power of orders beyond M goes to the last order's
 * bin. In such cells light of orders beyond M is most of what comes out (60 % of it in the castle
 * at β = 5/m); in a thinner cloud photons leave long before. No cell of the default scene comes
 * near it (its largest is 0.75, `cumulus bake default`). */
#ifndef PH_THICK_TAU /* -DPH_THICK_TAU=1e30: orders stop at M everywhere (the by-order measurements of docs/light.md §10) */
#define PH_THICK_TAU 20.0
#endif
#define PH_THICK_ORDERS 32768
/* With observers' positions: the direction toward each is taken again after this many cells of a
 * flight, from the stretch's midpoint (flush), so its error is of second order in the stretch's
 * length: 2 and 4 cells gave the same sweep (docs/light.md §10 session 7), 4 costs half the looks. */
#define PH_VIEW_RELOOK 4.0

static cu_v3 iso_dir(cu_rng *r) {
    double z = 1.0 - 2.0 * cu_rng_f64(r), phi = 2.0 * CU_PI * cu_rng_f64(r);
    double s = sqrt(fmax(0.0, 1.0 - z * z));
    return cu_v3_make(s * cos(phi), s * sin(phi), z);
}

static cu_v3 scatter_dir(const cu_phase *ph, cu_v3 in, cu_rng *r) {
    return ph ? cu_phase_sample(ph, in, r) : iso_dir(r);
}

/* With a truncation (desc.cut): rejection from p above the cut, accepted with p(cut)/p(μ), so the
 * directions follow p_c exactly; the share rejected is the peak's f < 1, so this ends. */
static cu_v3 scatter_cut(const cu_photons_desc *d, double pc, cu_v3 in, cu_rng *r) {
    for (;;) {
        cu_v3 o = scatter_dir(d->phase, in, r);
        double mu = cu_v3_dot(o, in);
        if (mu <= d->cut) return o;
        double pm = cu_phase_eval_exact(d->phase->model, d->phase->g, mu);
        if (cu_rng_f64(r) * pm <= pc) return o;
    }
}

/* Distance (in cell units) from u along d to the next boundary of cell i on one axis. */
static double to_boundary(double u, double d, int i) {
    if (d > 0) return ((double)(i + 1) - u) / d;
    if (d < 0) return ((double)i - u) / d;
    return INFINITY;
}

/* One free flight from (p, idx) along dir until optical depth tau is used up (true: a collision,
 * p and idx are its point and cell) or the photon leaves the grid (false). With a tally, a photon
 * that has scattered m times adds w·ℓ (and its moments) per cell crossed, and its order m + 1's
 * scattered power. */
#define PH_SEG_MAX 16 /* cells of one look's stretch of a flight held before they are tallied */
typedef struct ph_tally {
    double *ms, *flux, *opow;
    float *views;
    float pk[CU_PHOTONS_MAX_VIEWS]; /* this flight's p(dir·view_k) */
    /* With observers' positions: the cells (and w·ℓ) of the stretch since the last look, tallied
     * when it ends with p toward the observers from its midpoint. */
    size_t seg_ci[PH_SEG_MAX];
    float seg_q[PH_SEG_MAX];
    int nseg;
    /* With desc.view_tau: per stretch entry and view, w·ℓ·ρ·T (what the view sees of it), and the
     * current piece's ρ·T per view (skin_weights). */
    float seg_qv[PH_SEG_MAX][CU_PHOTONS_MAX_VIEWS];
    float wk[CU_PHOTONS_MAX_VIEWS];
} ph_tally;

/* This flight's p(dir·view_k): toward views[k], or toward the observer k from the point p (cells). */
static void look(const ph_ctx *c, ph_tally *t, const double p[3], cu_v3 dir) {
    const int nv = c->d->nviews;
    const float dx = (float)dir.x, dy = (float)dir.y, dz = (float)dir.z, hs = 0.5f * PH_PTAB;
    const float *ve = c->veye;
    const float px = (float)p[0], py = (float)p[1], pz = (float)p[2];
    for (int v = 0; v < nv; v++) {
        float mu;
        if (ve) {
            float ux = ve[v] - px, uy = ve[nv + v] - py, uz = ve[2 * nv + v] - pz;
            float r2 = ux * ux + uy * uy + uz * uz;
            mu = r2 > 0 ? (dx * ux + dy * uy + dz * uz) / sqrtf(r2) : 1.0f;
        } else {
            mu = dx * c->vdir[v] + dy * c->vdir[nv + v] + dz * c->vdir[2 * nv + v];
        }
        int j = (int)((mu + 1.0f) * hs + 0.5f);
        t->pk[v] = c->vtab[v][j < 0 ? 0 : (j > PH_PTAB ? PH_PTAB : j)];
    }
}

/* Tally the stretch held in t (its cells' w·ℓ times p toward each observer from the stretch's
 * midpoint p0 + dir·len/2): along a flight the cosine to an observer at distance r falls as
 * (1 − μ²)·s/r, so p from the stretch's start would be biased high by about that at half its length
 * (×1.04 at 30° from the sun for a cloud of ±25° in the view, docs/light.md §10 session 7); from
 * the midpoint the error is of second order. */
static void flush(const ph_ctx *c, ph_tally *t, const double p0[3], cu_v3 dir, double len) {
    if (!t->nseg) return;
    const double mid[3] = {p0[0] + dir.x * 0.5 * len, p0[1] + dir.y * 0.5 * len, p0[2] + dir.z * 0.5 * len};
    look(c, t, mid, dir);
    const int nv = c->d->nviews;
    for (int s = 0; s < t->nseg; s++) {
        float *tv = t->views + t->seg_ci[s] * (size_t)(nv + 1), q = t->seg_q[s];
        if (c->vtau)
            for (int k = 0; k < nv; k++) tv[k] += t->seg_qv[s][k] * t->pk[k];
        else
            for (int k = 0; k < nv; k++) tv[k] += q * t->pk[k];
        tv[nv] += q;
    }
    t->nseg = 0;
}

/* desc.medium's trilinear density at p (cells), as the path tracer sees it (cu_grid_sample). */
static double med_density(const ph_ctx *c, const double p[3]) {
    const cu_grid *g = c->med;
    const double h = g->voxel * c->mf;
    return cu_grid_sample(g, g->origin[0] + p[0] * h, g->origin[1] + p[1] * h, g->origin[2] + p[2] * h);
}

/* Where the line s + t·d (cells) crosses the box [0, n]³ for t >= 0: false if it misses. */
static bool box_clip(const ph_ctx *c, const double s[3], const double d[3], double *t0, double *t1) {
    const int n[3] = {c->nx, c->ny, c->nz};
    double lo = 0, hi = INFINITY;
    for (int a = 0; a < 3; a++) {
        if (d[a] == 0) {
            if (s[a] < 0 || s[a] > n[a]) return false;
            continue;
        }
        double ta = (0 - s[a]) / d[a], tb = (n[a] - s[a]) / d[a];
        if (ta > tb) {
            double x = ta;
            ta = tb, tb = x;
        }
        if (ta > lo) lo = ta;
        if (tb < hi) hi = tb;
    }
    *t0 = lo, *t1 = hi;
    return lo < hi;
}

/* Where each view sees a thick cloud (desc.view_tau): the weight of a point x for view k is
 * ρ(x)·T_k(x), T_k the transmittance from x toward the view through the medium's trilinear density,
 * marched (view_depth). A point where the trilinear interpolation of T_k at the voxel centres
 * (desc.view_tau, the view's τ swept as the sun's is for `direct`, here as T) is below
 * PH_SKIN_SEEN gets weight 0 without a march: deep inside the cloud from that side. The cell's
 * integral of the same weight (ph_skin_item) applies the same rule, so the ratio of the two is a
 * weighted mean of J. */
#define PH_SKIN_SEEN 1e-4
#define PH_SKIN_TAU_MAX 15.0
#define PH_SKIN_STEP 0.5     /* voxels: the skin rays' longest step (ph_skin_item) */
#define PH_SKIN_SPACING 0.25 /* voxels: the skin rays' spacing (at 0.5 a cloud's edge seen edge-on was
                                1/3 low: test_light_photons skin_integral_matches_a_quadrature_of_the_slab) */

/* The voxel-centre lattice around p (cells): the 8 corners' indices (clamped to the grid) and
 * trilinear weights, the same for every view (skin_seen). */
typedef struct skin_lat {
    size_t idx[8];
    double w[8];
} skin_lat;

static void skin_lattice(const ph_ctx *c, const double p[3], skin_lat *l) {
    const cu_grid *m = c->med;
    const int n[3] = {m->nx, m->ny, m->nz};
    int i0[3];
    double f[3];
    for (int a = 0; a < 3; a++) {
        double u = p[a] * c->mf - 0.5, fl = floor(u);
        i0[a] = (int)fl, f[a] = u - fl;
    }
    for (int q = 0; q < 8; q++) {
        int v[3];
        double w = 1;
        for (int a = 0; a < 3; a++) {
            int b = (q >> a) & 1;
            v[a] = i0[a] + b;
            v[a] = v[a] < 0 ? 0 : (v[a] >= n[a] ? n[a] - 1 : v[a]);
            w *= b ? f[a] : 1 - f[a];
        }
        l->idx[q] = cu_grid_index(m, v[0], v[1], v[2]);
        l->w[q] = w;
    }
}

/* The trilinear interpolation of view k's T at the voxel centres (desc.view_tau) on lattice l. */
static double skin_seen(const ph_ctx *c, int k, const skin_lat *l) {
    const float *vt = c->vtau + (size_t)k * c->nvox;
    double T = 0;
    for (int q = 0; q < 8; q++) T += l->w[q] * vt[l->idx[q]];
    return T;
}

/* A cell of the grid with no density within a voxel of it (majorant 0) at p + u·t (cells): true,
 * and *t_out where the line leaves it. */
static bool empty_cell(const ph_ctx *c, const double p[3], const double u[3], double t, double *t_out) {
    const int n[3] = {c->nx, c->ny, c->nz};
    int ce[3];
    double tx = INFINITY;
    for (int a = 0; a < 3; a++) {
        double pa = p[a] + u[a] * t;
        ce[a] = (int)floor(pa);
        ce[a] = ce[a] < 0 ? 0 : (ce[a] >= n[a] ? n[a] - 1 : ce[a]);
        double b = to_boundary(pa, u[a], ce[a]);
        if (b >= 0 && b < tx) tx = b;
    }
    if (c->maj[(size_t)ce[0] + (size_t)c->nx * ((size_t)ce[1] + (size_t)c->ny * (size_t)ce[2])] > 0) return false;
    *t_out = t + (tx > 1e-9 ? tx : 1e-9);
    return true;
}

/* The next plane of the voxel-centre lattice (where p·f − 0.5 is whole) on each axis after t, and
 * the spacing of the planes along the line. */
static void lattice_planes(double f, const double p[3], const double u[3], double t, double nxt[3], double dt[3]) {
    for (int a = 0; a < 3; a++) {
        double l0 = (p[a] + u[a] * t) * f - 0.5, fl = floor(l0), v = u[a] * f;
        if (v > 0) nxt[a] = t + (fl + 1 - l0) / v, dt[a] = 1 / v;
        else if (v < 0) nxt[a] = t + ((fl < l0 ? fl : fl - 1) - l0) / v, dt[a] = -1 / v;
        else nxt[a] = dt[a] = INFINITY;
    }
}

/* Optical depth from p (cells) along the unit u through the medium's trilinear density, stopping
 * at PH_SKIN_TAU_MAX or the grid's box. Exact up to rounding: the line is cut at the planes of the
 * voxel-centre lattice, and within one lattice cell the density is a cubic along it, which
 * Simpson's rule integrates exactly (two density samples per cell crossed); grid cells whose
 * majorant is 0 are crossed without samples. */
static double view_depth(const ph_ctx *c, const double p[3], const double u[3]) {
    double t0, t1;
    if (!box_clip(c, p, u, &t0, &t1)) return 0.0;
    const double f = c->mf, kc = c->d->extinction * c->med->voxel * f; /* per cell of ρ = 1 */
    double nxt[3], dt[3], t = t0, tau = 0, q[3], ra;
    lattice_planes(f, p, u, t, nxt, dt);
    for (int a = 0; a < 3; a++) q[a] = p[a] + u[a] * t;
    ra = med_density(c, q);
    while (t < t1 && tau < PH_SKIN_TAU_MAX) {
        double te;
        if (ra == 0 && empty_cell(c, p, u, t, &te)) { /* the density is 0 on its far side too */
            t = te;
            lattice_planes(f, p, u, t, nxt, dt);
            continue;
        }
        double tn = fmin(fmin(nxt[0], nxt[1]), fmin(nxt[2], t1));
        if (tn > t) {
            double tm = 0.5 * (t + tn), qm[3], qb[3];
            for (int a = 0; a < 3; a++) qm[a] = p[a] + u[a] * tm, qb[a] = p[a] + u[a] * tn;
            double rm = med_density(c, qm), rb = med_density(c, qb);
            tau += kc * (tn - t) * (ra + 4 * rm + rb) / 6;
            ra = rb;
            t = tn;
        }
        for (int a = 0; a < 3; a++)
            if (nxt[a] <= tn) nxt[a] += dt[a];
    }
    return tau;
}

/* The skin weights at p (cells) into t->wk: ρ(p)·T_k(p) per view. */
static void skin_weights(const ph_ctx *c, const double p[3], ph_tally *t) {
    const int nv = c->d->nviews;
    double rho = med_density(c, p);
    skin_lat l;
    if (rho > 0) skin_lattice(c, p, &l);
    for (int k = 0; k < nv; k++) {
        double w = 0;
        if (rho > 0 && skin_seen(c, k, &l) > PH_SKIN_SEEN) {
            const double u[3] = {c->vdir[k], c->vdir[nv + k], c->vdir[2 * nv + k]};
            w = rho * exp(-view_depth(c, p, u));
        }
        t->wk[k] = (float)w;
    }
}

/* With desc.medium, tau is the optical depth against the cell's majorant; at a tentative collision
 * the photon collides with probability ρ(x)/max, else it draws a new depth from rng and flies on. */
static bool fly(const ph_ctx *c, double p[3], int idx[3], cu_v3 dir, double tau, double w, int m, ph_tally *t,
                cu_rng *rng) {
    const double dv[3] = {dir.x, dir.y, dir.z};
    const int n[3] = {c->nx, c->ny, c->nz};
    const bool relook = t && t->views && c->veye;
    double since = 0; /* cells flown since the directions to the observers were taken */
    double p0[3] = {p[0], p[1], p[2]}; /* where that stretch began */
    if (relook) t->nseg = 0;
    for (;;) {
        double best = INFINITY;
        int axis = 0;
        for (int a = 0; a < 3; a++) {
            double ta = to_boundary(p[a], dv[a], idx[a]);
            if (ta < 0) ta = 0;
            if (ta < best) best = ta, axis = a;
        }
        size_t ci = (size_t)idx[0] + (size_t)c->nx * ((size_t)idx[1] + (size_t)c->ny * (size_t)idx[2]);
        double s = c->maj ? c->maj[ci] : c->sig[ci];
        bool hit = s * best >= tau;
        double l = hit ? tau / s : best;
        if (t) {
            t->ms[ci] += w * l;
            if (t->flux) t->flux[3 * ci] += w * l * dir.x, t->flux[3 * ci + 1] += w * l * dir.y, t->flux[3 * ci + 2] += w * l * dir.z;
            t->opow[m - 1] += w * l * c->sig[ci] * c->d->albedo;
            const bool skin = t->views && c->vtau;
            if (skin) { /* what each view sees of this piece: ρ·T at its middle */
                const double mid[3] = {p[0] + dv[0] * 0.5 * l, p[1] + dv[1] * 0.5 * l, p[2] + dv[2] * 0.5 * l};
                skin_weights(c, mid, t);
            }
            if (relook) { /* held until the stretch ends; a null collision goes on in the same entry */
                const int nv = c->d->nviews;
                int e = t->nseg && t->seg_ci[t->nseg - 1] == ci ? t->nseg - 1 : t->nseg;
                if (e == t->nseg) {
                    t->seg_ci[e] = ci, t->seg_q[e] = 0.0f, t->nseg++;
                    if (skin)
                        for (int k = 0; k < nv; k++) t->seg_qv[e][k] = 0.0f;
                }
                t->seg_q[e] += (float)(w * l);
                if (skin)
                    for (int k = 0; k < nv; k++) t->seg_qv[e][k] += (float)(w * l) * t->wk[k];
            } else if (t->views) { /* track length, weighted by p toward each view; [nv]: p = 1 */
                const int nv = c->d->nviews;
                float *tv = t->views + ci * (size_t)(nv + 1), q = (float)(w * l);
                for (int k = 0; k < nv; k++) tv[k] += (skin ? q * t->wk[k] : q) * t->pk[k];
                tv[nv] += q;
            }
        }
        for (int a = 0; a < 3; a++) p[a] += dv[a] * l;
        if (relook) since += l;
        if (hit && c->maj && cu_rng_f64(rng) * s > c->d->extinction * med_density(c, p) * c->med->voxel * c->mf) {
            tau = -log(1.0 - cu_rng_f64(rng)); /* a null collision */
            continue;
        }
        if (hit) {
            if (relook) flush(c, t, p0, dir, since);
            return true;
        }
        tau -= s * l;
        idx[axis] += dv[axis] > 0 ? 1 : -1;
        if (idx[axis] < 0 || idx[axis] >= n[axis] || !isfinite(l)) {
            if (relook) flush(c, t, p0, dir, isfinite(since) ? since : 0.0);
            return false;
        }
        if (relook && (since >= PH_VIEW_RELOOK || t->nseg == PH_SEG_MAX)) {
            flush(c, t, p0, dir, since);
            for (int a = 0; a < 3; a++) p0[a] = p[a];
            since = 0;
        }
    }
}

/* Where a straight line from s along d enters the box [0, n]³ (cell units): false if it misses. */
static bool enter_box(const ph_ctx *c, const double s[3], cu_v3 dir, double p[3], int idx[3]) {
    const double dv[3] = {dir.x, dir.y, dir.z};
    const int n[3] = {c->nx, c->ny, c->nz};
    double t0, t1;
    if (!box_clip(c, s, dv, &t0, &t1)) return false;
    for (int a = 0; a < 3; a++) {
        p[a] = s[a] + dv[a] * t0;
        int i = (int)floor(p[a]);
        idx[a] = i < 0 ? 0 : (i >= n[a] ? n[a] - 1 : i);
    }
    return true;
}

static void ph_chunk(void *vctx, int chunk, int thread) {
    (void)thread;
    ph_ctx *c = vctx;
    const cu_photons_desc *d = c->d;
    const int M = d->orders;
    const int nx = c->nx, ny = c->ny, nz = c->nz;
    const double albedo = d->albedo;
    ph_tally tally = {.ms = c->tally[chunk], .flux = c->ftally ? c->ftally[chunk] : NULL,
                      .opow = c->opow + (size_t)chunk * (size_t)(M - 1), .views = c->vtally ? c->vtally[chunk] : NULL};
    const long long N = d->photons;
    long long k0 = N * chunk / c->chunks, k1 = N * (chunk + 1) / c->chunks;
    const unsigned seed = d->seed ? d->seed : PH_DEFAULT_SEED;
    const cu_v3 down = cu_v3_scale(d->sun_dir, -1.0); /* the sunlight's propagation direction */
    const bool cut = d->phase && d->cut > -1.0 && d->cut < 1.0 && d->cut != 0.0;
    const double pc = cut ? cu_phase_eval_exact(d->phase->model, d->phase->g, d->cut) : 0.0;
#define SCATTER(in) (cut ? scatter_cut(d, pc, (in), &rng) : scatter_dir(d->phase, (in), &rng))
    const double ctr[3] = {0.5 * nx, 0.5 * ny, 0.5 * nz};
    const double Rb = 0.5 * sqrt((double)nx * nx + (double)ny * ny + (double)nz * nz) + 1e-9;
    cu_v3 sun_t, sun_b; /* the frame of the sun's beam, the same for every photon */
    cu_frame(down, &sun_t, &sun_b);
    for (long long k = k0; k < k1; k++) {
        cu_rng rng = cu_rng_seed(cu_hash3(seed, 0x5054u, (uint64_t)k), (uint64_t)k);
        double p[3];
        int idx[3];
        cu_v3 dir;
        double w = c->w0;
        if (d->birth == CU_PHOTONS_FROM_FIELD) {
            /* birth cell: stratified over k, then binary search of the power CDF */
            double u = ((double)k + cu_rng_f64(&rng)) / (double)N;
            size_t lo = 0, hi = c->ncell; /* cdf[lo] <= u < cdf[hi] */
            while (hi - lo > 1) {
                size_t mid = lo + (hi - lo) / 2;
                if (c->cdf[mid] <= u) lo = mid;
                else hi = mid;
            }
            if (!(c->sig[lo] > 0)) continue; /* only a zero-power cell at the CDF's end: no photon */
            idx[0] = (int)(lo % (size_t)nx), idx[1] = (int)((lo / (size_t)nx) % (size_t)ny);
            idx[2] = (int)(lo / ((size_t)nx * ny));
            for (int a = 0; a < 3; a++) p[a] = idx[a] + cu_rng_f64(&rng);
            /* with a medium: the position ∝ ρ within the cell, by rejection (a few tries at most
             * where the cell is nearly full; a cell whose majorant is far above its density keeps
             * the last try after 64) */
            for (int tries = 0; c->maj && tries < 64; tries++) {
                double rm = c->maj[lo] / (c->d->extinction * c->med->voxel * c->mf);
                if (cu_rng_f64(&rng) * rm <= med_density(c, p)) break;
                for (int a = 0; a < 3; a++) p[a] = idx[a] + cu_rng_f64(&rng);
            }
            dir = SCATTER(down);
        } else {
            /* from outside: the sun's beam, or sky/ground radiance from a random direction, through a
             * disk of the bounding sphere's radius across the grid (stratified over k for the sun) */
            cu_v3 prop = down;
            if (d->birth == CU_PHOTONS_FROM_SKY) {
                bool sky = cu_rng_f64(&rng) < c->p_sky;
                double z = cu_rng_f64(&rng), ph = 2.0 * CU_PI * cu_rng_f64(&rng), r = sqrt(fmax(0.0, 1.0 - z * z));
                prop = cu_v3_make(r * cos(ph), sky ? -z : z, r * sin(ph)); /* light from the sky travels down */
            }
            cu_v3 t = sun_t, b = sun_b;
            if (d->birth == CU_PHOTONS_FROM_SKY) cu_frame(prop, &t, &b);
            double u1, u2;
            if (d->birth == CU_PHOTONS_FROM_SUN) { /* the R2 sequence: low discrepancy over the disk */
                u1 = fmod(0.5 + 0.7548776662466927 * (double)k + 1e-3 * cu_rng_f64(&rng), 1.0);
                u2 = fmod(0.5 + 0.5698402909980532 * (double)k + 1e-3 * cu_rng_f64(&rng), 1.0);
            } else {
                u1 = cu_rng_f64(&rng), u2 = cu_rng_f64(&rng);
            }
            double rr = Rb * sqrt(u1), aa = 2.0 * CU_PI * u2;
            double s0[3];
            const double pv[3] = {prop.x, prop.y, prop.z}, tv[3] = {t.x, t.y, t.z}, bv[3] = {b.x, b.y, b.z};
            for (int a = 0; a < 3; a++) s0[a] = ctr[a] - 2.0 * Rb * pv[a] + rr * (cos(aa) * tv[a] + sin(aa) * bv[a]);
            if (!enter_box(c, s0, prop, p, idx)) continue;
            /* the first flight is the unscattered light (single scattering is the ray caster's) */
            if (!fly(c, p, idx, prop, -log(1.0 - cu_rng_f64(&rng)), 0, 1, NULL, &rng)) continue;
            w *= albedo;
            dir = SCATTER(prop);
        }
        for (int m = 1;; m++) { /* scatterings so far: the flight feeds order m + 1 */
            if (tally.views && !c->veye) look(c, &tally, p, dir); /* with observers: at each stretch's end (flush) */
            if (!fly(c, p, idx, dir, -log(1.0 - cu_rng_f64(&rng)), w, m < M ? m : M - 1, &tally, &rng)) break;
            if (m + 1 >= M && /* the next flight would feed order m + 2 > M: only in a thick cell */
                !(m + 1 < PH_THICK_ORDERS && c->sig[(size_t)idx[0] + (size_t)nx * ((size_t)idx[1] + (size_t)ny * (size_t)idx[2])] >
                                        PH_THICK_TAU))
                break;
            w *= albedo;
            if (!(w > 0)) break;
            dir = SCATTER(dir);
        }
    }
}

#undef SCATTER

/* The phase function blurred on the sphere by a Gaussian of width sigma (radians), at the table's
 * PH_PTAB + 1 cosines: p~ = Σ_l (2l + 1)/2 · p_l · exp(−l(l + 1)σ²/2) · P_l(μ), p_l = ∫ p·P_l dμ
 * (a midpoint rule in θ, PH_BLUR_NODES nodes; l up to where the kernel is below 1e-6, at most
 * PH_BLUR_LMAX). With a smooth light field the tally with p~ has the same mean as with p (the kernel
 * keeps l = 0 exactly and l = 1 within σ²), and far less variance where p is peaked. */
#define PH_BLUR_NODES 4096
#define PH_BLUR_LMAX 400
static void ph_blur(const cu_phase *ph, double sigma, double cut, float *out) {
    const double pc = cu_phase_eval_exact(ph->model, ph->g, cut); /* the peak above the cut is blurred, the rest kept */
    int L = (int)ceil(sqrt(2.0 * 13.8 / (sigma * sigma)));
    if (L > PH_BLUR_LMAX) L = PH_BLUR_LMAX;
    double pl[PH_BLUR_LMAX + 1] = {0};
    for (int i = 0; i < PH_BLUR_NODES; i++) {
        double th = CU_PI * (i + 0.5) / PH_BLUR_NODES, mu = cos(th);
        double w = fmax(cu_phase_eval_exact(ph->model, ph->g, mu) - pc, 0.0) * sin(th) * (CU_PI / PH_BLUR_NODES);
        double a = 1.0, b = mu; /* P_0, P_1 */
        pl[0] += w * a;
        if (L >= 1) pl[1] += w * b;
        for (int l = 2; l <= L; l++) {
            double cq = ((2.0 * l - 1.0) * mu * b - (l - 1.0) * a) / l;
            a = b, b = cq;
            pl[l] += w * cq;
        }
    }
    for (int l = 0; l <= L; l++) pl[l] *= (2.0 * l + 1.0) / 2.0 * exp(-0.5 * l * (l + 1.0) * sigma * sigma);
    for (int j = 0; j <= PH_PTAB; j++) {
        double mu = -1.0 + 2.0 * j / PH_PTAB, a = 1.0, b = mu, s = pl[0] + (L >= 1 ? pl[1] * mu : 0.0);
        for (int l = 2; l <= L; l++) {
            double cq = ((2.0 * l - 1.0) * mu * b - (l - 1.0) * a) / l;
            a = b, b = cq;
            s += pl[l] * cq;
        }
        out[j] = (float)(fmin(cu_phase_eval_exact(ph->model, ph->g, mu), pc) + (s > 0 ? s : 0.0));
    }
}

/* desc.view_skin for view k: per cell the mean of the skin weight ρ·T_k (skin_weights), by
 * parallel rays toward the view PH_SKIN_SPACING apart, each marched away from the view through the
 * trilinear density (steps of at most 0.5 optical depths and PH_SKIN_STEP, Simpson on each; cells
 * with majorant 0 crossed without samples) until PH_SKIN_TAU_MAX or the box; each step adds
 * ρ·T·ℓ·(ray spacing)² at its middle to that point's cell, where T̃ says the view sees it. */
typedef struct ph_skin_ctx {
    const ph_ctx *c;
    float *out;
} ph_skin_ctx;

static void ph_skin_item(void *vctx, int k, int thread) {
    (void)thread;
    const ph_skin_ctx *sc = vctx;
    const ph_ctx *c = sc->c;
    const int nv = c->d->nviews;
    float *out = sc->out + (size_t)k * c->ncell;
    const double u[3] = {c->vdir[k], c->vdir[nv + k], c->vdir[2 * nv + k]};
    cu_v3 e1, e2;
    cu_frame(cu_v3_make(u[0], u[1], u[2]), &e1, &e2);
    const double ev1[3] = {e1.x, e1.y, e1.z}, ev2[3] = {e2.x, e2.y, e2.z};
    const double n[3] = {c->nx, c->ny, c->nz}, ctr[3] = {0.5 * n[0], 0.5 * n[1], 0.5 * n[2]};
    const double R = 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    const double sp = PH_SKIN_SPACING / c->mf, kc = c->d->extinction * c->med->voxel * c->mf, hmax = PH_SKIN_STEP / c->mf;
    double *acc = calloc(c->ncell, sizeof(double));
    if (!acc) { /* no memory: no skin for this view (the caller falls back to ms) */
        memset(out, 0, c->ncell * sizeof(float));
        return;
    }
    const int nr = (int)ceil(2 * R / sp);
    for (int i = 0; i < nr; i++)
        for (int j = 0; j < nr; j++) {
            const double a = -R + (i + 0.5) * sp, b = -R + (j + 0.5) * sp, d[3] = {-u[0], -u[1], -u[2]};
            double o[3], t0, t1;
            for (int x = 0; x < 3; x++) o[x] = ctr[x] + u[x] * 2 * R + a * ev1[x] + b * ev2[x];
            if (!box_clip(c, o, d, &t0, &t1)) continue;
            double t = t0, h = hmax, tau = 0, qa[3] = {o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t};
            double ra = med_density(c, qa);
            while (t < t1 && tau < PH_SKIN_TAU_MAX) {
                double te;
                if (ra == 0 && empty_cell(c, o, d, t, &te)) { /* a cell with majorant 0: on to its far side */
                    t = te;
                    continue;
                }
                if (t + h > t1) h = t1 - t;
                double m = t + 0.5 * h, q[3] = {o[0] + d[0] * m, o[1] + d[1] * m, o[2] + d[2] * m};
                double qb[3] = {o[0] + d[0] * (t + h), o[1] + d[1] * (t + h), o[2] + d[2] * (t + h)};
                double r = med_density(c, q), rb = med_density(c, qb), x = kc * h * (ra + 4 * r + rb) / 6; /* Simpson */
                if (x > 0.5 && h > hmax / 1024) {
                    h *= 0.5;
                    continue;
                }
                bool seen = false;
                if (r > 0) {
                    skin_lat l;
                    skin_lattice(c, q, &l);
                    seen = skin_seen(c, k, &l) > PH_SKIN_SEEN;
                }
                if (seen) {
                    int ci[3];
                    for (int y = 0; y < 3; y++) {
                        ci[y] = (int)floor(q[y]);
                        ci[y] = ci[y] < 0 ? 0 : (ci[y] >= (int)n[y] ? (int)n[y] - 1 : ci[y]);
                    }
                    acc[(size_t)ci[0] + (size_t)c->nx * ((size_t)ci[1] + (size_t)c->ny * (size_t)ci[2])] +=
                        r * exp(-(tau + 0.5 * x)) * h * sp * sp;
                }
                tau += x;
                t += h;
                ra = rb;
                if (x < 0.125 && h < 4 * hmax) h = fmin(4 * hmax, 2 * h);
            }
        }
    for (size_t i = 0; i < c->ncell; i++) {
        float v = (float)acc[i];
        out[i] = v < 1e-30f ? 0.0f : v;
    }
    free(acc);
}

/* The per-view tallies' sums over the chunks, a block of PH_VSUM_CELLS cells per item: each value
 * is 0 + chunk 0 + chunk 1 + ... in double (the same sums in the same order for any threads). */
#define PH_VSUM_CELLS 1024
typedef struct ph_vsum_ctx {
    const ph_ctx *c;
    double scale;
    size_t blocks;
} ph_vsum_ctx;

static void ph_vsum(void *vctx, int item, int thread) {
    (void)thread;
    const ph_vsum_ctx *vc = vctx;
    const ph_ctx *c = vc->c;
    const cu_photons_desc *d = c->d;
    const int nv = d->nviews, chunks = c->chunks;
    const size_t n = c->ncell, i0 = (size_t)item * PH_VSUM_CELLS;
    const size_t i1 = i0 + PH_VSUM_CELLS < n ? i0 + PH_VSUM_CELLS : n;
    for (size_t i = i0; i < i1; i++)
        for (int v = 0; v <= nv; v++) {
            const size_t j = i * (size_t)(nv + 1) + (size_t)v;
            double acc = 0.0;
            for (int k = 0; k < chunks; k++) acc += c->vtally[k][j];
            float x = (float)(acc * vc->scale);
            (v < nv ? d->view_ms + (size_t)v * n : d->view_norm)[i] = x < 1e-30f ? 0.0f : x;
        }
}

cu_status cu_photons_ms(const cu_photons_desc *d, float *ms, float *flux, double *order_power, cu_error *err) {
    const cu_grid *g = d->grid;
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    if (d->orders < 2 || d->orders > CU_PHOTONS_MAX_ORDERS || d->photons < 1 || d->photons > CU_PHOTONS_MAX) {
        cu_error_set(err, CU_EXIT_INPUT, "light: photons %d or orders %d out of range (1..%d, 2..%d)", d->photons,
                     d->orders, CU_PHOTONS_MAX, CU_PHOTONS_MAX_ORDERS);
        return CU_EXIT_INPUT;
    }
    if (d->birth == CU_PHOTONS_FROM_FIELD && !d->direct) {
        cu_error_set(err, CU_EXIT_INPUT, "light: photons born from a source field need the field (direct)");
        return CU_EXIT_INPUT;
    }
    if (d->nviews < 0 || d->nviews > CU_PHOTONS_MAX_VIEWS || (d->nviews > 0 && (!d->views || !d->view_ms || !d->view_norm))) {
        cu_error_set(err, CU_EXIT_INPUT, "light: %d per-view tallies (0..%d, with their directions and output)", d->nviews,
                     CU_PHOTONS_MAX_VIEWS);
        return CU_EXIT_INPUT;
    }
    const int nv = d->nviews;
    memset(ms, 0, n * sizeof(float));
    if (flux) memset(flux, 0, 3 * n * sizeof(float));
    if (nv) memset(d->view_ms, 0, (size_t)nv * n * sizeof(float)), memset(d->view_norm, 0, n * sizeof(float));
    if (order_power) memset(order_power, 0, (size_t)(d->orders - 1) * sizeof(double));
    const double h = g->voxel, vol = h * h * h, ss = d->extinction * d->albedo;
    const bool field = d->birth == CU_PHOTONS_FROM_FIELD;
    double *cdf = field ? malloc((n + 1) * sizeof(double)) : NULL; /* only born-scattered photons need it */
    float *maj = NULL; /* desc.medium's majorants */
    float *sig = malloc(n * sizeof(float));
    if ((field && !cdf) || !sig) goto oom_early;
    double P = 0;
    if (field) cdf[0] = 0;
    for (size_t i = 0; i < n; i++) {
        float r = g->density[i] > 0 ? g->density[i] : 0.0f;
        sig[i] = (float)(d->extinction * r * h);
        if (!field) continue;
        double pc = ss * r * (double)d->direct[i] * vol;
        P += pc > 0 ? pc : 0;
        cdf[i + 1] = P;
    }
    if (!field) { /* power entering the bounding sphere's disk, per unit I0 */
        double Rb = 0.5 * h * sqrt((double)g->nx * g->nx + (double)g->ny * g->ny + (double)g->nz * g->nz);
        double A = CU_PI * Rb * Rb;
        P = d->birth == CU_PHOTONS_FROM_SUN ? A : 2.0 * CU_PI * (fmax(d->sky, 0) + fmax(d->ground, 0)) * A;
    }
    if (!(P > 0) || !(d->albedo > 0)) {
        free(cdf);
        free(sig);
        return 0;
    }
    const cu_grid *med = d->medium;
    const int mf = d->medium_f;
    if (med) {
        if (mf < 1 || (med->nx + mf - 1) / mf != g->nx || (med->ny + mf - 1) / mf != g->ny ||
            (med->nz + mf - 1) / mf != g->nz) {
            free(cdf);
            free(sig);
            cu_error_set(err, CU_EXIT_INPUT, "light: the photons' medium (%dx%dx%d voxels, %d a cell) does not match their %dx%dx%d cells",
                         med->nx, med->ny, med->nz, mf, g->nx, g->ny, g->nz);
            return CU_EXIT_INPUT;
        }
        if (!(maj = malloc(n * sizeof(float)))) goto oom_early;
        /* a cell's majorant: the largest voxel from one before its first to one past its last on each
         * axis (the trilinear density in the cell is a convex combination of those) */
        for (int z = 0; z < g->nz; z++)
            for (int y = 0; y < g->ny; y++)
                for (int x = 0; x < g->nx; x++) {
                    float mx = 0.0f;
                    for (int vz = z * mf - 1; vz <= (z + 1) * mf; vz++)
                        for (int vy = y * mf - 1; vy <= (y + 1) * mf; vy++)
                            for (int vx = x * mf - 1; vx <= (x + 1) * mf; vx++) {
                                if (vx < 0 || vy < 0 || vz < 0 || vx >= med->nx || vy >= med->ny || vz >= med->nz) continue;
                                float r = med->density[cu_grid_index(med, vx, vy, vz)];
                                if (r > mx) mx = r;
                            }
                    maj[cu_grid_index(g, x, y, z)] = (float)(d->extinction * mx * h) * 1.0001f;
                }
    }
    if (field) {
        for (size_t i = 1; i <= n; i++) cdf[i] /= P;
        cdf[n] = 1.0;
    }
    /* Chunks from the cell count alone (never the thread count): the same bytes for any threads. */
    size_t per = n * (sizeof(double) * (flux ? 4 : 1) + sizeof(float) * (nv ? (size_t)nv + 1 : 0));
    int chunks = (int)(PH_TALLY_BUDGET / (per ? per : 1));
    if (chunks > PH_MAX_CHUNKS) chunks = PH_MAX_CHUNKS;
    if (nv && chunks > PH_VIEW_CHUNKS) chunks = PH_VIEW_CHUNKS; /* each chunk zeroes and sums (nviews + 1) per cell */
    /* at least PH_CHUNK_PHOTONS photons per chunk: each chunk zeroes and sums a whole tally */
    if (chunks > d->photons / PH_CHUNK_PHOTONS) chunks = d->photons / PH_CHUNK_PHOTONS;
    if (chunks < 1) chunks = 1;
    ph_ctx c = {.d = d, .nx = g->nx, .ny = g->ny, .nz = g->nz, .ncell = n, .cdf = cdf, .sig = sig, .med = med, .mf = mf, .maj = maj,
                .vtau = med && nv && d->view_tau && d->view_skin ? d->view_tau : NULL,
                .nvox = med ? (size_t)med->nx * (size_t)med->ny * (size_t)med->nz : 0,
                .w0 = P / (double)d->photons, .chunks = chunks,
                .p_sky = d->sky + d->ground > 0 ? fmax(d->sky, 0) / (fmax(d->sky, 0) + fmax(d->ground, 0)) : 1.0};
    float *ptab = NULL;
    if (nv) {
        if (!(ptab = malloc(((PH_PTAB + 1) * (1 + (size_t)PH_BLUR_TABLES) + 6 * (size_t)nv) * sizeof(float))) ||
            !(c.vtally = calloc((size_t)chunks, sizeof(float *)))) {
            free(ptab);
            free(maj);
            goto oom_early;
        }
        for (int j = 0; j <= PH_PTAB; j++) {
            double mu = -1.0 + 2.0 * j / PH_PTAB;
            ptab[j] = (float)(d->phase ? cu_phase_eval_exact(d->phase->model, d->phase->g, mu) : 1.0);
        }
        /* per view: p itself toward the sun, blurred further from it (PH_BLUR_LEVELS widths) */
        bool made[PH_BLUR_TABLES + 1] = {true};
        const cu_v3 down = cu_v3_scale(d->sun_dir, -1.0);
        for (int v = 0; v < nv; v++) {
            double th = acos(cu_clamp(cu_v3_dot(cu_v3_norm(d->views[v]), down), -1.0, 1.0)) / CU_DEG;
            double wd = PH_BLUR_MAX * cu_clamp((th - PH_BLUR_FROM) / (90.0 - PH_BLUR_FROM), 0.0, 1.0) +
                        (PH_BLUR_BACK - PH_BLUR_MAX) * cu_clamp((th - PH_BLUR_BACK_FROM) / (PH_BLUR_BACK_AT - PH_BLUR_BACK_FROM), 0.0, 1.0);
            int lev = d->phase ? (int)floor(wd / PH_BLUR_STEP + 0.5) : 0;
            if (lev > PH_BLUR_TABLES) lev = PH_BLUR_TABLES;
            float *tb = ptab + (size_t)lev * (PH_PTAB + 1);
            if (!made[lev]) ph_blur(d->phase, PH_BLUR_MAX * CU_DEG * lev / PH_BLUR_LEVELS, cos(PH_BLUR_CUT * CU_DEG), tb), made[lev] = true;
            c.vtab[v] = tb;
        }
        float *vd = ptab + (PH_PTAB + 1) * (1 + (size_t)PH_BLUR_TABLES);
        for (int v = 0; v < nv; v++)
            vd[v] = (float)d->views[v].x, vd[nv + v] = (float)d->views[v].y, vd[2 * nv + v] = (float)d->views[v].z;
        if (d->view_eyes) {
            float *ve = vd + 3 * nv;
            for (int v = 0; v < nv; v++) {
                ve[v] = (float)((d->view_eyes[v].x - g->origin[0]) / h);
                ve[nv + v] = (float)((d->view_eyes[v].y - g->origin[1]) / h);
                ve[2 * nv + v] = (float)((d->view_eyes[v].z - g->origin[2]) / h);
            }
            c.veye = ve;
        }
        c.ptab = ptab;
        c.vdir = vd;
        for (int k = 0; k < chunks; k++)
            if (!(c.vtally[k] = calloc(n * (size_t)(nv + 1), sizeof(float)))) goto oom;
    }
    c.tally = calloc((size_t)chunks, sizeof(double *));
    if (flux && !(c.ftally = calloc((size_t)chunks, sizeof(double *)))) goto oom;
    c.opow = calloc((size_t)chunks * (size_t)(d->orders - 1), sizeof(double));
    if (!c.tally || !c.opow) goto oom;
    for (int k = 0; k < chunks; k++)
        if (!(c.tally[k] = calloc(n, sizeof(double))) || (flux && !(c.ftally[k] = calloc(3 * n, sizeof(double)))))
            goto oom;
    cu_parallel_for(chunks, d->threads, ph_chunk, &c);
    /* Σ w·ℓ is in cell units: ·h for metres, / V for the fluence, / 4π for the radiance. */
    const double scale = h / vol / (4.0 * CU_PI);
    for (size_t i = 0; i < n; i++) {
        double s = 0;
        for (int k = 0; k < chunks; k++) s += c.tally[k][i];
        float v = (float)(s * scale);
        ms[i] = v < 1e-30f ? 0.0f : v;
        if (flux && v > 0)
            for (int a = 0; a < 3; a++) {
                double fs = 0;
                for (int k = 0; k < chunks; k++) fs += c.ftally[k][3 * i + (size_t)a];
                flux[3 * i + (size_t)a] = (float)(fs * scale);
            }
    }
    if (nv) { /* per cell the chunks' sums in chunk order (0 + chunk 0 + chunk 1 ...), blocks of cells in parallel */
        ph_vsum_ctx vc = {&c, scale, (n + PH_VSUM_CELLS - 1) / PH_VSUM_CELLS};
        cu_parallel_for((int)vc.blocks, d->threads, ph_vsum, &vc);
    }
    if (c.vtau) { /* what each view sees of each cell (one item per view: the same bytes for any threads) */
        ph_skin_ctx sk = {&c, d->view_skin};
        cu_parallel_for(nv, d->threads, ph_skin_item, &sk);
    }
    if (order_power)
        for (int k = 0; k < chunks; k++)
            for (int j = 0; j < d->orders - 1; j++) order_power[j] += c.opow[(size_t)k * (size_t)(d->orders - 1) + (size_t)j];
    for (int k = 0; k < chunks; k++) {
        free(c.tally[k]);
        if (c.ftally) free(c.ftally[k]);
    }
    free(c.tally);
    free(c.ftally);
    free(c.opow);
    for (int k = 0; nv && k < chunks; k++) free(c.vtally[k]);
    free(c.vtally);
    free(ptab);
    free(maj);
    free(cdf);
    free(sig);
    return 0;
oom:
    for (int k = 0; k < chunks; k++) {
        if (c.tally) free(c.tally[k]);
        if (c.ftally) free(c.ftally[k]);
    }
    free(c.tally);
    free(c.ftally);
    free(c.opow);
    for (int k = 0; c.vtally && k < chunks; k++) free(c.vtally[k]);
    free(c.vtally);
    free(ptab);
    free(maj);
oom_early:
    free(cdf);
    free(sig);
    cu_error_set(err, CU_EXIT_IO, "light: out of memory for the photon tallies");
    return CU_EXIT_IO;
}
