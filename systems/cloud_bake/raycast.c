/* raycast.c — the ray caster of paper §5.3 (docs/contract.md §3.6); see raycast.h for the model.
 *
 * Why it looks the way it does: a bake casts ~2 million rays (34 images of 256²) through a 100³
 * grid, so the inner loop is what the bake's speed is. The three sampled fields are interleaved
 * into one float4 per cell (ρ, direct, ms, 0) so one trilinear fetch is 8 aligned 16-byte loads
 * and 7 vector lerps; the grid is padded with a ring of zero cells so the loop has no bounds
 * checks; the phase function is evaluated once per ray (μ is constant along a ray); and a brick
 * grid of occupancy flags lets a ray jump over empty space without touching the cells.
 *
 * Coordinates: "U-space" is padded cell space, U = (p − origin)/h + 0.5, so source cell i has its
 * centre at U = i + 1 and the source grid box is U ∈ [0.5, n + 0.5]. Ray parameters inside are in
 * voxels (t·h metres).
 */
#include "cloud_bake/raycast.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"

typedef float v4f __attribute__((vector_size(16)));

static bool pick_simd(bool generic_loop);

cu_v3 cu_yaw_to_world(cu_v3 o, double yaw_deg) {
    double c = cos(yaw_deg * CU_DEG), s = sin(yaw_deg * CU_DEG);
    return cu_v3_make(o.x * c - o.z * s, o.y, o.x * s + o.z * c);
}

cu_v3 cu_yaw_to_object(cu_v3 w, double yaw_deg) {
    double c = cos(yaw_deg * CU_DEG), s = sin(yaw_deg * CU_DEG);
    return cu_v3_make(w.x * c + w.z * s, w.y, -w.x * s + w.z * c);
}

typedef struct init_ctx {
    cu_volume *v;
    const cu_grid *g;
    const cu_light_field *lf;
} init_ctx;

/* The isotropic ms channel: ω·(ms + ambient), negative parts clamped (e >= 0 already). */
static inline float ms_channel(float b, float e, float omega) {
    float m = (b > 0 ? b : 0.0f) + e;
    return m > 0 ? m * omega : 0;
}

/* Interleave one source slice; negative or NaN densities (the formula allows ρs < 0) would mean
 * negative extinction, which no medium has: they are clamped to 0 here. */
/* Padded z plane z of the cells to 0 (the border stays 0; init_pack fills the inside). */
static void init_zero(void *vctx, int z, int thread) {
    (void)thread;
    cu_volume *v = ((init_ctx *)vctx)->v;
    const size_t plane = (size_t)v->px * (size_t)v->py * 4;
    memset(v->cells + (size_t)z * plane, 0, plane * sizeof(float));
}

static void init_pack(void *vctx, int z, int thread) {
    (void)thread;
    init_ctx *c = vctx;
    cu_volume *v = c->v;
    const cu_grid *g = c->g;
    for (int y = 0; y < g->ny; y++)
        for (int x = 0; x < g->nx; x++) {
            size_t si = cu_grid_index(g, x, y, z);
            size_t di = ((size_t)(x + 1) + (size_t)v->px * ((size_t)(y + 1) + (size_t)v->py * (size_t)(z + 1))) * 4;
            float rho = g->density[si];
            if (!(rho > 0)) rho = 0;
            v->cells[di + 0] = rho;
            if (c->lf) {
                float a = c->lf->direct[si], b = c->lf->ms[si];
                float e = c->lf->ambient ? c->lf->ambient[si] : 0.0f;
                if (!(e > 0)) e = 0;
                v->cells[di + 1] = a > 0 ? a : 0;
                /* ω·ms: saves a multiply per sample. Ambient light is isotropic like the paper's ms,
                 * so it shares ms's channel — unless ms has an angular shape (ms_lobes), which
                 * ambient light must not take: then it has the fourth channel to itself. */
                if (v->ms_shape.ms_lobes > 0) {
                    v->cells[di + 2] = b > 0 ? b * v->omega : 0;
                    v->cells[di + 3] = e * v->omega;
                } else {
                    v->cells[di + 2] = ms_channel(b, e, v->omega);
                }
            }
        }
}

/* A cell flag covers the 8 corners a sample with that floor() reads. */
static void init_cells(void *vctx, int z, int thread) {
    (void)thread;
    cu_volume *v = ((init_ctx *)vctx)->v;
    const size_t sx = 1, sy = (size_t)v->px, sz = (size_t)v->px * (size_t)v->py;
    const float *c = v->cells;
    for (int y = 0; y + 1 < v->py; y++)
        for (int x = 0; x + 1 < v->px; x++) {
            size_t i = (size_t)x + (size_t)v->px * ((size_t)y + (size_t)v->py * (size_t)z);
            bool any = c[i * 4] > 0 || c[(i + sx) * 4] > 0 || c[(i + sy) * 4] > 0 || c[(i + sx + sy) * 4] > 0 ||
                       c[(i + sz) * 4] > 0 || c[(i + sx + sz) * 4] > 0 || c[(i + sy + sz) * 4] > 0 ||
                       c[(i + sx + sy + sz) * 4] > 0;
            v->cell_occupied[i] = (uint8_t)any;
        }
}

/* A brick is occupied when any cell a sample inside it (or one cell off, for rounding) can touch
 * has density: padded cells [bB − 1, bB + B + 1]. */
static void init_bricks(void *vctx, int bz, int thread) {
    (void)thread;
    cu_volume *v = ((init_ctx *)vctx)->v;
    const int B = CU_VOLUME_BRICK;
    for (int by = 0; by < v->by; by++)
        for (int bx = 0; bx < v->bx; bx++) {
            int occ = 0;
            int z0 = bz * B - 1, z1 = bz * B + B + 1, y0 = by * B - 1, y1 = by * B + B + 1, x0 = bx * B - 1,
                x1 = bx * B + B + 1;
            if (z0 < 0) z0 = 0;
            if (y0 < 0) y0 = 0;
            if (x0 < 0) x0 = 0;
            if (z1 > v->pz - 1) z1 = v->pz - 1;
            if (y1 > v->py - 1) y1 = v->py - 1;
            if (x1 > v->px - 1) x1 = v->px - 1;
            for (int z = z0; z <= z1 && !occ; z++)
                for (int y = y0; y <= y1 && !occ; y++)
                    for (int x = x0; x <= x1; x++)
                        if (v->cells[((size_t)x + (size_t)v->px * ((size_t)y + (size_t)v->py * (size_t)z)) * 4] > 0) {
                            occ = 1;
                            break;
                        }
            v->brick_occupied[(size_t)bx + (size_t)v->bx * ((size_t)by + (size_t)v->by * (size_t)bz)] = (uint8_t)occ;
        }
}

cu_status cu_volume_init(cu_volume *v, const cu_volume_desc *d, cu_error *err) {
    memset(v, 0, sizeof *v);
    const cu_grid *g = d ? d->grid : NULL;
    if (!g || !g->density || g->nx < 1 || g->ny < 1 || g->nz < 1 || !(g->voxel > 0)) {
        cu_error_set(err, CU_EXIT_INPUT, "BAKE: ray caster needs a non-empty density grid");
        return CU_EXIT_INPUT;
    }
    const cu_light_field *lf = d->light;
    if (lf && (lf->nx != g->nx || lf->ny != g->ny || lf->nz != g->nz || !lf->direct || !lf->ms)) {
        cu_error_set(err, CU_EXIT_INPUT, "BAKE: light field %dx%dx%d does not match the grid %dx%dx%d", lf->nx, lf->ny,
                     lf->nz, g->nx, g->ny, g->nz);
        return CU_EXIT_INPUT;
    }
    if (!isfinite(d->extinction) || d->extinction < 0 || !isfinite(d->albedo) || d->albedo < 0) {
        cu_error_set(err, CU_EXIT_INPUT, "BAKE: extinction and albedo must be finite and >= 0");
        return CU_EXIT_INPUT;
    }
    v->nx = g->nx;
    v->ny = g->ny;
    v->nz = g->nz;
    v->px = g->nx + 2;
    v->py = g->ny + 2;
    v->pz = g->nz + 2;
    v->voxel = g->voxel;
    memcpy(v->origin, g->origin, sizeof v->origin);
    v->beta = (float)d->extinction;
    v->omega = (float)d->albedo;
    v->step = (float)(d->step > 0 ? d->step : 0.5);
    v->t_min = (float)(d->t_min == 0 ? 1e-4 : (d->t_min < 0 ? 0.0 : d->t_min));
    v->exact_alpha = d->exact_alpha;
    v->lit = lf != NULL;
    v->phase = d->phase;
    v->sun_dir = cu_v3_norm(d->sun_dir);
    v->simd = pick_simd(d->generic_loop);
    memset(&v->ms_shape, 0, sizeof v->ms_shape);
    v->has_ambient = lf && lf->ambient;
    v->split_light = lf && lf->ambient_sky_unit && lf->ambient_ground_unit ? lf : NULL;
    v->dir_light = lf && (lf->ms_dir || lf->ms_peak || lf->ms_view) && !(d->ms_lobes && lf->ms_lobes > 0) ? lf : NULL;
    if (lf && d->ms_lobes && lf->ms_lobes > 0 && lf->ms_lobes <= CU_LIGHT_MS_LOBES) {
        v->ms_shape.ms_lobes = lf->ms_lobes;
        memcpy(v->ms_shape.ms_lobe_g, lf->ms_lobe_g, sizeof lf->ms_lobe_g);
        memcpy(v->ms_shape.ms_lobe_w, lf->ms_lobe_w, sizeof lf->ms_lobe_w);
    }

    size_t ncell = (size_t)v->px * (size_t)v->py * (size_t)v->pz;
    v->cells = aligned_alloc(64, (ncell * 4 * sizeof(float) + 63) / 64 * 64);
    v->bx = (v->px + CU_VOLUME_BRICK - 1) / CU_VOLUME_BRICK;
    v->by = (v->py + CU_VOLUME_BRICK - 1) / CU_VOLUME_BRICK;
    v->bz = (v->pz + CU_VOLUME_BRICK - 1) / CU_VOLUME_BRICK;
    v->brick_occupied = calloc((size_t)v->bx * (size_t)v->by * (size_t)v->bz, 1);
    v->cell_occupied = calloc(ncell, 1);
    if (!v->cells || !v->brick_occupied || !v->cell_occupied) {
        cu_volume_fini(v);
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory for a %dx%dx%d sample volume", g->nx, g->ny, g->nz);
        return CU_EXIT_IO;
    }
    /* Zeroing and three passes over z-slices, each slice written by one item: the same bytes for
     * any thread count, and a 512³ grid (1 GB of cells) is prepared in seconds rather than tens of them. */
    init_ctx ic = {v, g, lf};
    cu_parallel_for(v->pz, d->threads, init_zero, &ic);
    cu_parallel_for(g->nz, d->threads, init_pack, &ic);
    cu_parallel_for(v->pz - 1, d->threads, init_cells, &ic);
    cu_parallel_for(v->bz, d->threads, init_bricks, &ic);
    float rho_max = 0; /* the densest voxel decides whether the volume is optically thick */
    const size_t nsrc = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    for (size_t i = 0; i < nsrc; i++)
        if (g->density[i] > rho_max) rho_max = g->density[i];
    v->thick_sun = false; /* a field without direct light (the sun below the horizon) stays without */
    for (size_t i = 0; lf && i < nsrc && !v->thick_sun; i++) v->thick_sun = lf->direct[i] > 0;
    v->thick = (double)v->beta * v->voxel * rho_max > CU_VOLUME_THICK_TAU && cu_v3_len(v->sun_dir) > 0.5; /* a sun to march to */
    return 0;
}

void cu_volume_fini(cu_volume *v) {
    if (!v) return;
    free(v->cells);
    free(v->brick_occupied);
    free(v->cell_occupied);
    v->cell_occupied = NULL;
    v->cells = NULL;
    v->brick_occupied = NULL;
}

/* Clip the line U0 + t·d to the source grid box in U-space; [*t0, *t1] in, narrowed out.
 * Returns false when nothing is left. */
static bool clip_box_grown(const cu_volume *v, const double U0[3], const double d[3], double *t0, double *t1,
                           double grow) {
    const double lo = 0.5 - grow, hi[3] = {v->nx + 0.5 + grow, v->ny + 0.5 + grow, v->nz + 0.5 + grow};
    double a = *t0, b = *t1;
    for (int k = 0; k < 3; k++) {
        if (fabs(d[k]) < 1e-300) {
            if (U0[k] < lo || U0[k] > hi[k]) return false;
            continue;
        }
        double inv = 1.0 / d[k];
        double ta = (lo - U0[k]) * inv, tb = (hi[k] - U0[k]) * inv;
        if (ta > tb) {
            double s = ta;
            ta = tb;
            tb = s;
        }
        if (ta > a) a = ta;
        if (tb < b) b = tb;
    }
    if (!(b > a)) return false;
    *t0 = a;
    *t1 = b;
    return true;
}

static bool clip_box(const cu_volume *v, const double U0[3], const double d[3], double *t0, double *t1) {
    return clip_box_grown(v, U0, d, t0, t1, 0.0);
}

/* The march state shared by the lit and the depth-only loops. */
typedef struct march {
    float o[3], d[3];   /* U-space origin (at the clipped entry) and unit direction */
    float dt;           /* step, voxels */
    int nsteps;
    float kx;           /* optical depth per unit density per step: β·h·dt */
    float tb_inv[3];    /* 1/d or ±inf, for brick exits */
} march;

/* The inner loop, twice (see raycast_march.inc): generic, and AVX2 + FMA where available. */
#define MARCH_RAYS 4 /* rays traced side by side by trace_group */
#define MARCH_NAME(x) x##_generic
#include "cloud_bake/raycast_march.inc"
#undef MARCH_NAME

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(CUMULUS_NO_SIMD)
#define CU_MARCH_V3 1
#pragma GCC push_options
#pragma GCC target("avx2,fma")
#pragma GCC optimize("fp-contract=fast")
#define MARCH_NAME(x) x##_v3
#define MARCH_GROUP 1 /* and the march of MARCH_RAYS rays side by side (trace_group) */
#include "cloud_bake/raycast_march.inc"
#undef MARCH_GROUP
#undef MARCH_NAME
#pragma GCC pop_options
#endif

/* Whether a volume uses the AVX2 + FMA loop: where the CPU has it, unless the desc asks for the
 * generic one (cu_volume_desc.generic_loop, e.g. to compare them). */
static bool pick_simd(bool generic_loop) {
#ifdef CU_MARCH_V3
    __builtin_cpu_init();
    return !generic_loop && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
    (void)generic_loop;
    return false;
#endif
}

static int run_march(const cu_volume *v, const march *m, int k0, bool lit, float P, float A, float *L_io,
                     float *T_io, float *tau_io, int *samples_io) {
#ifdef CU_MARCH_V3
    if (v->simd) return run_march_v3(v, m, k0, lit, P, A, L_io, T_io, tau_io, samples_io);
#endif
    return run_march_generic(v, m, k0, lit, P, A, L_io, T_io, tau_io, samples_io);
}

/* Set up the march for the line U0 + t·d over [t0, t1] (U-space, voxels). */
static bool setup_march(const cu_volume *v, const double U0[3], const double d[3], double t0, double t1, march *m) {
    if (!clip_box(v, U0, d, &t0, &t1)) return false;
    double len = t1 - t0;
    int n = (int)ceil(len / v->step);
    if (n < 1) n = 1;
    m->nsteps = n;
    m->dt = (float)(len / n);
    m->kx = v->beta * (float)v->voxel * m->dt;
    for (int k = 0; k < 3; k++) {
        m->o[k] = (float)(U0[k] + d[k] * t0);
        m->d[k] = (float)d[k];
        m->tb_inv[k] = d[k] != 0 ? (float)(1.0 / d[k]) : INFINITY;
    }
    return true;
}

static void to_U(const cu_volume *v, cu_v3 p, double U[3]) {
    U[0] = (p.x - v->origin[0]) / v->voxel + 0.5;
    U[1] = (p.y - v->origin[1]) / v->voxel + 0.5;
    U[2] = (p.z - v->origin[2]) / v->voxel + 0.5;
}

/* p(μ)/(4π) for a ray with direction d: μ = (−L)·(−d) = L·d. With an angular shape of ms (lobes),
 * *q = cu_light_ms_phase(μ) and the value returned is p(μ)/(4π)/q: the march then sums
 * T·σs·(direct·p/(4π)/q + ω·ms) and the caller multiplies the radiance by q, so the inner loop is
 * the same for both models (and with q = 1, the paper's isotropic model, bit for bit unchanged). */
static float ray_phase(const cu_volume *v, cu_v3 d, float *q) {
    double mu = cu_clamp(cu_v3_dot(v->sun_dir, d), -1.0, 1.0);
    double p = v->phase ? cu_phase_eval(v->phase, mu) : 1.0;
    *q = 1.0f;
    if (v->ms_shape.ms_lobes > 0) {
        double qq = cu_light_ms_phase(&v->ms_shape, mu);
        if (qq > 1e-20 && isfinite(qq)) { /* HG lobes with |g| < 1 are positive everywhere */
            *q = (float)qq;
            return (float)(p / (4.0 * CU_PI) / qq);
        }
    }
    return (float)(p / (4.0 * CU_PI));
}

/* A lit march stopped at sample k: with exact alpha the rest of the line adds its optical depth;
 * the radiance gets the ms shape's factor q back (ray_phase). */
static void finish_ray(const cu_volume *v, const march *m, int k, float L, float T, float tau, int samples, float q,
                       cu_ray_result *r) {
    if (v->exact_alpha && k < m->nsteps) run_march(v, m, k, false, 0, 0, &L, &T, &tau, &samples);
    if (q != 1.0f) L *= q;
    r->radiance = L;
    r->tau = tau;
    r->alpha = (float)-expm1(-(double)tau);
    r->samples = samples;
}

/* ---- optically thick volumes (cu_volume.thick; docs/light.md §10 "Optically thick clouds") -----
 * At β·ρ·h of tens per voxel the light a view ray gathers comes from a skin far thinner than one
 * voxel or one step: the one-sample-per-step march puts it at the step's middle, and the direct
 * light interpolated from voxel centres (exp(−τ) there: 1 outside, 0 one voxel in) has nothing to do
 * with the light where the ray stops. So in a thick volume a lit ray is marched here instead:
 *  - a step whose optical depth exceeds THICK_SUB is cut into sub-steps of at most THICK_SUB each
 *    (the trilinear density at each sub-step's middle), so T falls where the density is;
 *  - at every sample the sun's optical depth is marched from the sample itself through the same
 *    trilinear density (sun_depth: adaptive steps of at most THICK_SUN_DTAU, stopping at
 *    THICK_SUN_TAU_MAX or the grid's box), which in a thick cloud ends within a voxel or two;
 *  - ms (and ambient light) is the density-weighted interpolation Σwρ·ms / Σwρ of the 8 corners,
 *    so the skin of a surface voxel takes that voxel's light instead of a ramp down to the empty
 *    neighbours' zero.
 * Scalar and in double; only thick volumes come here (the default scene has none). */
#define THICK_SUB 0.5
#define THICK_SUB_MAX 4096
#define THICK_SUN_DTAU 0.5
#define THICK_SUN_TAU_MAX 15.0

/* The 8 corners of the cell containing U (U-space, inside the padded box): the trilinear ρ, and
 * Σwρ·c for the light channels 1..3. */
static inline double thick_fetch(const cu_volume *v, const double U[3], double lw[4]) {
    int ix = (int)U[0], iy = (int)U[1], iz = (int)U[2];
    if (ix < 0) ix = 0;
    if (iy < 0) iy = 0;
    if (iz < 0) iz = 0;
    if (ix > v->px - 2) ix = v->px - 2;
    if (iy > v->py - 2) iy = v->py - 2;
    if (iz > v->pz - 2) iz = v->pz - 2;
    double fx = U[0] - ix, fy = U[1] - iy, fz = U[2] - iz;
    double rho = 0;
    if (lw) lw[0] = lw[1] = lw[2] = lw[3] = 0;
    for (int c = 0; c < 8; c++) {
        int ax = c & 1, ay = (c >> 1) & 1, az = c >> 2;
        double w = (ax ? fx : 1 - fx) * (ay ? fy : 1 - fy) * (az ? fz : 1 - fz);
        const float *cell = v->cells + ((size_t)(ix + ax) + (size_t)v->px * ((size_t)(iy + ay) + (size_t)v->py * (size_t)(iz + az))) * 4;
        double wr = w * cell[0];
        rho += wr;
        if (lw && wr > 0) {
            lw[0] += wr;
            lw[1] += wr * cell[1];
            lw[2] += wr * cell[2];
            lw[3] += wr * cell[3];
        }
    }
    return rho;
}

/* Optical depth from U toward the sun (U-space, voxel units) through the trilinear density. */
static double sun_depth(const cu_volume *v, const double U[3]) {
    const double L[3] = {v->sun_dir.x, v->sun_dir.y, v->sun_dir.z}, kv = (double)v->beta * v->voxel;
    double t0 = 0, t1 = INFINITY; /* the trilinear density's support: the grid box grown by half a voxel */
    if (!clip_box_grown(v, U, L, &t0, &t1, 0.5)) return 0.0;
    double h = 0.5, tau = 0, t = 0;
    while (t < t1 && tau < THICK_SUN_TAU_MAX) {
        if (t + h > t1) h = t1 - t;
        double m = t + 0.5 * h, P[3] = {U[0] + L[0] * m, U[1] + L[1] * m, U[2] + L[2] * m};
        double x = kv * thick_fetch(v, P, NULL) * h;
        if (x > THICK_SUN_DTAU && h > 1.0 / 1024) { /* too thick a step: halve it and retry */
            h *= 0.5;
            continue;
        }
        tau += x;
        t += h;
        if (x < 0.25 * THICK_SUN_DTAU && h < 0.5) h = fmin(0.5, 2 * h);
    }
    return tau;
}

static void thick_trace(const cu_volume *v, const march *m, double P, double A, float q, cu_ray_result *r) {
    const double kx = m->kx, dt = m->dt, tmin = v->t_min;
    double L = 0, T = 1, tau = 0;
    int samples = 0, k = 0;
    for (; k < m->nsteps; k++) {
        double t = (k + 0.5) * dt, U[3], lw[4];
        for (int a = 0; a < 3; a++) U[a] = m->o[a] + (double)m->d[a] * t;
        int ci = (int)U[0] + v->px * ((int)U[1] + v->py * (int)U[2]);
        if (!v->cell_occupied[ci]) continue;
        samples++;
        /* the step's optical depth, bounded by its middle and both ends */
        double rmax = thick_fetch(v, U, NULL);
        for (int e = -1; e <= 1; e += 2) {
            double E[3];
            for (int a = 0; a < 3; a++) E[a] = U[a] + (double)m->d[a] * 0.5 * dt * e;
            double re = thick_fetch(v, E, NULL);
            if (re > rmax) rmax = re;
        }
        if (!(rmax > 0)) continue;
        int n = (int)ceil(kx * rmax / THICK_SUB);
        if (n < 1) n = 1;
        if (n > THICK_SUB_MAX) n = THICK_SUB_MAX;
        bool stop = false;
        /* adaptive sub-steps from dt/n: halved where one would exceed THICK_SUB, doubled where
         * one is under a quarter of it (empty stretches of the step cost a few samples) */
        const double s1 = t + 0.5 * dt, hmin = dt / THICK_SUB_MAX;
        double s = t - 0.5 * dt, h = dt / n;
        while (s < s1 && !stop) {
            if (s + h > s1) h = s1 - s;
            double ts = s + 0.5 * h, S[3];
            for (int a = 0; a < 3; a++) S[a] = m->o[a] + (double)m->d[a] * ts;
            double rho = thick_fetch(v, S, lw);
            double x = kx / dt * rho * h;
            if (x > THICK_SUB && h > hmin) {
                h *= 0.5;
                continue;
            }
            s += h;
            if (x < 0.25 * THICK_SUB) h *= 2;
            if (!(x > 0)) continue;
            tau += x;
            double a = -expm1(-x), Ta = T * a;
            /* the sun's depth only where its light could still count (1e-5 of what the ray has) */
            double direct = v->thick_sun && Ta * P >= 1e-5 * L ? exp(-sun_depth(v, S)) : 0.0;
            double J = direct * P + lw[2] / lw[0] + (A != 0 ? A * lw[3] / lw[0] : 0.0);
            L += Ta * J;
            T -= Ta;
            stop = T < tmin;
        }
        if (stop) {
            k++;
            break;
        }
    }
    if (v->exact_alpha) /* the rest of the line's optical depth, one midpoint sample per step */
        for (; k < m->nsteps; k++) {
            double U[3];
            for (int a = 0; a < 3; a++) U[a] = m->o[a] + (double)m->d[a] * (k + 0.5) * dt;
            tau += kx * thick_fetch(v, U, NULL);
        }
    finish_ray(v, m, m->nsteps, (float)L, (float)T, (float)tau, samples, q, r);
}

void cu_volume_trace(const cu_volume *v, cu_v3 o, cu_v3 d, cu_ray_result *r) {
    memset(r, 0, sizeof *r);
    d = cu_v3_norm(d);
    double U0[3], dd[3] = {d.x, d.y, d.z};
    to_U(v, o, U0);
    march m;
    if (v->thick && v->lit) { /* the march over the trilinear density's whole support */
        double t0 = 0.0, t1 = INFINITY;
        if (!clip_box_grown(v, U0, dd, &t0, &t1, 0.5)) return;
        int n = (int)ceil((t1 - t0) / v->step);
        m.nsteps = n < 1 ? 1 : n;
        m.dt = (float)((t1 - t0) / m.nsteps);
        m.kx = v->beta * (float)v->voxel * m.dt;
        for (int a = 0; a < 3; a++) {
            m.o[a] = (float)(U0[a] + dd[a] * t0);
            m.d[a] = (float)dd[a];
            m.tb_inv[a] = dd[a] != 0 ? (float)(1.0 / dd[a]) : INFINITY;
        }
        float q = 1.0f, P = ray_phase(v, d, &q);
        thick_trace(v, &m, P * v->omega, v->ms_shape.ms_lobes > 0 && v->has_ambient ? 1.0f / q : 0.0f, q, r);
        return;
    }
    if (!setup_march(v, U0, dd, 0.0, INFINITY, &m)) return;
    float L = 0, T = 1, tau = 0;
    int samples = 0;
    float q = 1.0f;
    float P = v->lit ? ray_phase(v, d, &q) : 0.0f;
    /* with an ms shape the march sums T·σs·(direct·p/(4π)/q + ω·ms + ω·ambient/q), then × q */
    float A = v->lit && v->ms_shape.ms_lobes > 0 && v->has_ambient ? 1.0f / q : 0.0f;
    int k = run_march(v, &m, 0, v->lit, P * v->omega, A, &L, &T, &tau, &samples);
    finish_ray(v, &m, k, L, T, tau, samples, q, r);
}

/* MARCH_RAYS rays from o at once: exactly cu_volume_trace for each (the AVX2 loop marches them
 * side by side, run_march_pair; the generic one one after the other). */
static void trace_group(const cu_volume *v, cu_v3 o, const cu_v3 *dirs, cu_ray_result *r) {
#ifdef CU_MARCH_V3
    if (v->simd && v->lit && !v->thick) {
        march m[MARCH_RAYS];
        ray2_v3 ray[MARCH_RAYS];
        float P[MARCH_RAYS], A[MARCH_RAYS], q[MARCH_RAYS];
        bool hit[MARCH_RAYS];
        for (int i = 0; i < MARCH_RAYS; i++) {
            cu_v3 d = cu_v3_norm(dirs[i]);
            memset(&r[i], 0, sizeof r[i]);
            memset(&ray[i], 0, sizeof ray[i]);
            double U0[3], dd[3] = {d.x, d.y, d.z};
            to_U(v, o, U0);
            q[i] = 1.0f;
            P[i] = A[i] = 0.0f;
            hit[i] = setup_march(v, U0, dd, 0.0, INFINITY, &m[i]);
            if (!hit[i]) continue;
            P[i] = ray_phase(v, d, &q[i]) * v->omega;
            A[i] = v->ms_shape.ms_lobes > 0 && v->has_ambient ? 1.0f / q[i] : 0.0f;
            ray[i] = (ray2_v3){.m = &m[i], .T = 1.0f, .live = true,
                               .sx = m[i].d[0] * m[i].dt, .sy = m[i].d[1] * m[i].dt, .sz = m[i].d[2] * m[i].dt};
        }
        run_march_pair_v3(v, ray, P, A);
        for (int i = 0; i < MARCH_RAYS; i++)
            if (hit[i]) finish_ray(v, &m[i], ray[i].k, ray[i].L, ray[i].T, ray[i].tau, ray[i].samples, q[i], &r[i]);
        return;
    }
#endif
    for (int i = 0; i < MARCH_RAYS; i++) cu_volume_trace(v, o, dirs[i], &r[i]);
}

double cu_volume_line_depth(const cu_volume *v, cu_v3 p, cu_v3 d) {
    d = cu_v3_norm(d);
    double U0[3], dd[3] = {d.x, d.y, d.z};
    to_U(v, p, U0);
    march m;
    if (!setup_march(v, U0, dd, -INFINITY, INFINITY, &m)) return 0.0;
    float L = 0, T = 1, tau = 0;
    int samples = 0;
    run_march(v, &m, 0, false, 0, 0, &L, &T, &tau, &samples);
    return tau;
}

typedef struct render_ctx {
    const cu_volume *v;
    const cu_camera *cam;
    float I0[3];
    cu_image *img;
    uint64_t *row_samples;
    int k; /* supersampling: output pixel = mean of k×k rays of the camera's grid */
} render_ctx;

static void render_row(void *vctx, int y, int thread) {
    (void)thread;
    render_ctx *c = vctx;
    const cu_camera *cam = c->cam;
    uint64_t n = 0;
    for (int x = 0; x < cam->width; x += MARCH_RAYS) {
        cu_ray_result r[MARCH_RAYS];
        int nr = x + MARCH_RAYS <= cam->width ? MARCH_RAYS : cam->width - x;
        if (nr == MARCH_RAYS) {
            cu_v3 d[MARCH_RAYS];
            for (int i = 0; i < MARCH_RAYS; i++) d[i] = cu_camera_ray(cam, x + i + 0.5, y + 0.5);
            trace_group(c->v, cam->eye, d, r);
        } else {
            for (int i = 0; i < nr; i++) cu_volume_trace(c->v, cam->eye, cu_camera_ray(cam, x + i + 0.5, y + 0.5), &r[i]);
        }
        for (int i = 0; i < nr; i++) {
            float *px = c->img->rgba + ((size_t)y * (size_t)cam->width + (size_t)(x + i)) * 4;
            px[0] = r[i].radiance * c->I0[0];
            px[1] = r[i].radiance * c->I0[1];
            px[2] = r[i].radiance * c->I0[2];
            px[3] = r[i].alpha;
            n += (uint64_t)r[i].samples;
        }
    }
    c->row_samples[y] = n;
}

/* Output row y of a supersampled render: every output pixel is the mean of the k×k rays of the
 * camera's own (full-resolution) pixel grid that it covers, i.e. exactly the k×k box filter a
 * mip chain applies to the full-resolution image (up to float rounding). Each pixel sums its rays
 * in one fixed order, so the bytes do not depend on the thread count. */
static void render_row_ss(void *vctx, int y, int thread) {
    (void)thread;
    render_ctx *c = vctx;
    const cu_camera *cam = c->cam;
    const int k = c->k, w = cam->width / k;
    const double inv = 1.0 / ((double)k * (double)k);
    uint64_t n = 0;
    for (int x = 0; x < w; x++) {
        double L = 0, A = 0;
        /* the k×k rays in row-major order, MARCH_RAYS at a time, summed in that order */
        for (int s0 = 0; s0 < k * k; s0 += MARCH_RAYS) {
            int nr = k * k - s0 < MARCH_RAYS ? k * k - s0 : MARCH_RAYS;
            cu_v3 d[MARCH_RAYS];
            cu_ray_result r[MARCH_RAYS];
            for (int q = 0; q < nr; q++)
                d[q] = cu_camera_ray(cam, x * k + (s0 + q) % k + 0.5, y * k + (s0 + q) / k + 0.5);
            if (nr == MARCH_RAYS) trace_group(c->v, cam->eye, d, r);
            else
                for (int q = 0; q < nr; q++) cu_volume_trace(c->v, cam->eye, d[q], &r[q]);
            for (int q = 0; q < nr; q++) {
                L += r[q].radiance;
                A += r[q].alpha;
                n += (uint64_t)r[q].samples;
            }
        }
        float *px = c->img->rgba + ((size_t)y * (size_t)w + (size_t)x) * 4;
        /* the mean of the full-resolution pixels r·I0, which is I0 times the mean radiance */
        float Lm = (float)(L * inv);
        px[0] = Lm * c->I0[0];
        px[1] = Lm * c->I0[1];
        px[2] = Lm * c->I0[2];
        px[3] = (float)(A * inv);
    }
    c->row_samples[y] = n;
}

/* The flux term of ms (light.h, ms_dir) for one image: a copy of the cells whose ms channel holds
 * ω·(max(0, ms + ms_dir·ω_o) + ambient), ω_o the unit direction from the cloud's centre (the object
 * origin) toward the eye, or against the view direction for an eye at the centre. One direction
 * per image: across a baked view (3 km away, ±6°) the cosine changes by under 1 %. */
typedef struct dir_ctx {
    const cu_volume *v;
    float *cells;
    cu_v3 o;
    float peak; /* delta-M's peak light toward o: p_HG(ms_peak_g, (−L)·o)/(4π) */
    const float *vms; /* the per-view tally toward o on the voxels, or NULL (then ms + ms_dir·o) */
    const float *src; /* NULL: cells are repacked in place; else each slice is first copied from src */
} dir_ctx;

static void dir_pack(void *vctx, int z, int thread) {
    (void)thread;
    dir_ctx *c = vctx;
    const cu_volume *v = c->v;
    const cu_light_field *lf = v->dir_light;
    const size_t n = (size_t)lf->nx * (size_t)lf->ny * (size_t)lf->nz;
    const float ox = (float)c->o.x, oy = (float)c->o.y, oz = (float)c->o.z;
    if (c->src) { /* this slice's copy, packed while it is in the cache (the padding slices: dir_cells) */
        const size_t sl = (size_t)v->px * (size_t)v->py * 4, at = sl * (size_t)(z + 1);
        memcpy(c->cells + at, c->src + at, sl * sizeof(float));
    }
    for (int y = 0; y < lf->ny; y++)
        for (int x = 0; x < lf->nx; x++) {
            size_t si = (size_t)x + (size_t)lf->nx * ((size_t)y + (size_t)lf->ny * (size_t)z);
            size_t di = ((size_t)(x + 1) + (size_t)v->px * ((size_t)(y + 1) + (size_t)v->py * (size_t)(z + 1))) * 4;
            float b = lf->ms[si];
            float e = lf->ambient ? lf->ambient[si] : 0.0f;
            if (!(e > 0)) e = 0;
            if (c->vms) b = lf->ms[si] > 0 && c->vms[si] > 0 ? c->vms[si] : 0.0f;
            else if (!(b > 0)) b = 0;
            else if (lf->ms_dir) b += lf->ms_dir[si] * ox + lf->ms_dir[n + si] * oy + lf->ms_dir[2 * n + si] * oz;
            if (lf->ms_peak) b = (b > 0 ? b : 0.0f) + lf->ms_peak[si] * c->peak;
            c->cells[di + 2] = ms_channel(b, e, v->omega);
        }
}

static void dir_repack(const cu_volume *v, float *cells, const float *src, cu_v3 eye, cu_v3 fwd, int threads) {
    double r = cu_v3_len(eye);
    dir_ctx c = {v, cells, r > 1e-9 ? cu_v3_scale(eye, 1.0 / r) : cu_v3_scale(cu_v3_norm(fwd), -1.0), 0.0f, NULL, src};
    float *vms = NULL;
    int k = cu_light_view_find(v->dir_light, c.o);
    if (k >= 0 && (vms = malloc((size_t)v->nx * (size_t)v->ny * (size_t)v->nz * sizeof(float)))) {
        cu_light_view_ms_threads(v->dir_light, k, vms, threads);
        c.vms = vms;
    } /* no tally toward o (or no memory for it): the flux term */
    if (v->dir_light->ms_peak) {
        double mu = cu_clamp(-cu_v3_dot(v->sun_dir, c.o), -1.0, 1.0);
        c.peak = (float)(cu_phase_eval_exact(CU_PHASE_HENYEY_GREENSTEIN, v->dir_light->ms_peak_g, mu) / (4.0 * CU_PI));
    }
    cu_parallel_for(v->dir_light->nz, threads, dir_pack, &c);
    free(vms);
}

static float *dir_cells(const cu_volume *v, const cu_camera *cam, int threads) {
    size_t bytes = (size_t)v->px * (size_t)v->py * (size_t)v->pz * 4 * sizeof(float);
    float *cells = aligned_alloc(64, (bytes + 63) / 64 * 64);
    if (!cells) return NULL;
    const size_t sl = (size_t)v->px * (size_t)v->py * 4; /* the two padding slices; dir_pack copies the rest */
    memcpy(cells, v->cells, sl * sizeof(float));
    memcpy(cells + sl * (size_t)(v->pz - 1), v->cells + sl * (size_t)(v->pz - 1), sl * sizeof(float));
    dir_repack(v, cells, v->cells, cam->eye, cam->fwd, threads);
    return cells;
}

void cu_volume_aim(cu_volume *v, cu_v3 eye, cu_v3 fwd, int threads) {
    if (v->dir_light && v->lit && v->cells) dir_repack(v, v->cells, NULL, eye, fwd, threads);
}

/* The cells of one ambient part of a split light field: no direct light, the isotropic channel
 * ω·amb (amb the part's unit-radiance field), nothing in the fourth. */
typedef struct amb_ctx {
    const cu_volume *v;
    float *cells;
    const float *amb;
} amb_ctx;

static void amb_pack(void *vctx, int z, int thread) {
    (void)thread;
    amb_ctx *c = vctx;
    const cu_volume *v = c->v;
    for (int y = 0; y < v->ny; y++)
        for (int x = 0; x < v->nx; x++) {
            size_t si = (size_t)x + (size_t)v->nx * ((size_t)y + (size_t)v->ny * (size_t)z);
            size_t di = ((size_t)(x + 1) + (size_t)v->px * ((size_t)(y + 1) + (size_t)v->py * (size_t)(z + 1))) * 4;
            float e = c->amb[si];
            c->cells[di + 1] = 0.0f;
            c->cells[di + 2] = ms_channel(0.0f, e > 0 ? e : 0.0f, v->omega);
            c->cells[di + 3] = 0.0f;
        }
}

/* Split ambient light (cu_volume.split_light): R = the sun's light per unit I0, G = a unit sky's,
 * B = a unit ground's; alpha from the sun's cast (the same density, the same march). */
static cu_status render_split(const cu_volume *v, const cu_camera *cam, int k, int threads, cu_image *img,
                              uint64_t *samples, cu_error *err) {
    cu_volume sun = *v;
    sun.split_light = NULL;
    cu_status st = cu_volume_render_supersampled(&sun, cam, NULL, k, threads, img, samples, err);
    if (st) return st;
    size_t bytes = (size_t)v->px * (size_t)v->py * (size_t)v->pz * 4 * sizeof(float);
    cu_volume part = *v;
    part.split_light = part.dir_light = NULL;
    part.has_ambient = false;
    part.ms_shape.ms_lobes = 0;
    if (!(part.cells = aligned_alloc(64, (bytes + 63) / 64 * 64))) {
        cu_image_free(img);
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory for a view's sample volume");
        return CU_EXIT_IO;
    }
    memcpy(part.cells, v->cells, bytes);
    for (int c = 1; c <= 2 && !st; c++) {
        amb_ctx ac = {v, part.cells, c == 1 ? v->split_light->ambient_sky_unit : v->split_light->ambient_ground_unit};
        cu_parallel_for(v->nz, threads, amb_pack, &ac);
        cu_image one;
        uint64_t ns = 0;
        if ((st = cu_volume_render_supersampled(&part, cam, NULL, k, threads, &one, &ns, err))) break;
        const size_t np = (size_t)img->width * (size_t)img->height;
        for (size_t i = 0; i < np; i++) img->rgba[i * 4 + (size_t)c] = one.rgba[i * 4];
        if (samples) *samples += ns;
        cu_image_free(&one);
    }
    free(part.cells);
    if (st) cu_image_free(img);
    return st;
}

cu_status cu_volume_render_supersampled(const cu_volume *v, const cu_camera *cam, const double irradiance[3], int k,
                                        int threads, cu_image *img, uint64_t *samples, cu_error *err) {
    if (k < 1) k = 1;
    if (v->split_light && v->lit) return render_split(v, cam, k, threads, img, samples, err);
    cu_volume view; /* with the flux term: this image's own ms channel */
    if (v->dir_light && v->lit) {
        view = *v;
        if (!(view.cells = dir_cells(v, cam, threads))) {
            cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory for a view's sample volume");
            return CU_EXIT_IO;
        }
        view.dir_light = NULL;
        cu_status st = cu_volume_render_supersampled(&view, cam, irradiance, k, threads, img, samples, err);
        free(view.cells);
        return st;
    }
    if (cam->width % k || cam->height % k) {
        cu_error_set(err, CU_EXIT_INPUT, "BAKE: a %dx%d camera cannot be supersampled by %d", cam->width, cam->height, k);
        return CU_EXIT_INPUT;
    }
    int w = cam->width / k, h = cam->height / k;
    if (cu_image_alloc(img, w, h)) {
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory for a %dx%d image", w, h);
        return CU_EXIT_IO;
    }
    uint64_t *rows = calloc((size_t)h, sizeof *rows);
    if (!rows) {
        cu_image_free(img);
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory");
        return CU_EXIT_IO;
    }
    render_ctx c = {v, cam, {1, 1, 1}, img, rows, k};
    if (irradiance)
        for (int q = 0; q < 3; q++) c.I0[q] = (float)irradiance[q];
    /* k = 1 keeps the one-ray loop: full-resolution images stay byte for byte what they were */
    cu_parallel_for(h, threads, k == 1 ? render_row : render_row_ss, &c);
    if (samples) {
        uint64_t s = 0;
        for (int y = 0; y < h; y++) s += rows[y];
        *samples = s;
    }
    free(rows);
    return 0;
}

cu_status cu_volume_render(const cu_volume *v, const cu_camera *cam, const double irradiance[3], int threads,
                           cu_image *img, uint64_t *samples, cu_error *err) {
    return cu_volume_render_supersampled(v, cam, irradiance, 1, threads, img, samples, err);
}

typedef struct trans_ctx {
    const cu_volume *v;
    cu_v3 center, right, up, dir;
    double size;
    int res;
    cu_image *img;
} trans_ctx;

static void trans_row(void *vctx, int y, int thread) {
    (void)thread;
    trans_ctx *c = vctx;
    double vy = 1.0 - (y + 0.5) / c->res * 2.0;
    for (int x = 0; x < c->res; x++) {
        double ux = (x + 0.5) / c->res * 2.0 - 1.0;
        cu_v3 p = cu_v3_add(c->center, cu_v3_add(cu_v3_scale(c->right, ux * 0.5 * c->size),
                                                  cu_v3_scale(c->up, vy * 0.5 * c->size)));
        double tau = cu_volume_line_depth(c->v, p, c->dir);
        float t = (float)exp(-tau);
        float *px = c->img->rgba + ((size_t)y * (size_t)c->res + (size_t)x) * 4;
        px[0] = px[1] = px[2] = t;
        px[3] = 1.0f;
    }
}

cu_status cu_volume_render_transmittance(const cu_volume *v, cu_v3 center, cu_v3 right, cu_v3 up, cu_v3 dir,
                                         double size, int resolution, int threads, cu_image *img, cu_error *err) {
    if (cu_image_alloc(img, resolution, resolution)) {
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory for a %dx%d image", resolution, resolution);
        return CU_EXIT_IO;
    }
    trans_ctx c = {v, center, right, up, cu_v3_norm(dir), size, resolution, img};
    cu_parallel_for(resolution, threads, trans_row, &c);
    return 0;
}
