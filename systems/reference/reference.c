/* reference.c — the reference path tracer (docs/contract.md §3.7).
 *
 * The pieces, in the order a path meets them:
 *   - world → grid: each cloud's ray is expressed in its grid's voxel coordinates u (voxel centres
 *     at i + 0.5), while the ray parameter t stays in world metres, so every cloud along a ray
 *     shares one t and σt = β·ρ(u(t)) needs no rescaling;
 *   - majorant walker: a resumable DDA over blocks of B³ voxels that consumes optical depth against
 *     the block maxima; the block's maximum covers the voxels one beyond its faces, so it bounds the
 *     trilinear density anywhere in the block (a convex combination of those voxels);
 *   - free flight (delta tracking) over all clouds at once: one tentative-collision stream per cloud,
 *     the nearest wins; a null collision only re-draws that cloud's stream (the others are still
 *     valid because Poisson processes are memoryless);
 *   - transmittance by ratio tracking, a product over clouds, with Russian roulette when it is small;
 *   - the path: at each real collision the weight takes ω, the sun is added by next-event estimation
 *     ω·T(x→sun)·p(μ)/(4π) (μ = L·d, the cosine between −L and −d), the next direction is sampled
 *     exactly from p, and roulette keeps the weight bounded. Nothing is clamped or truncated.
 * The image loop runs progressive passes; pixel p, sample s always uses the stream hash(seed, p, s).
 */
#include "reference/reference.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_light/phase.h"
#include "core/util.h"

#define REF_INF DBL_MAX

typedef struct ref_vol {
    const float *rho;
    int n[3];
    double inv_voxel;
    double origin[3];
    double cy, sy;           /* yaw */
    cu_v3 pos;
    double beta, albedo;
    cu_phase phase;
    int B, nb[3];
    float *maj;              /* block maxima of ρ; owned */
} ref_vol;

struct cu_ref_scene {
    ref_vol *vols;
    int count;
    cu_v3 sun;
    bool sun_visible;
    double irradiance[3];
    int max_order;
    double guide;            /* ε: fraction of continuations drawn toward the sun lobe (0 = off) */
    bool two_sample;         /* the extra sun-lobe direction per vertex (MIS) */
    double amb_sky, amb_ground; /* cu_ref_desc.ambient_* */
};

/* The ambient radiance a path escaping along d sees (0 without ambient light). */
static double ambient_seen(const cu_ref_scene *s, cu_v3 d) { return d.y > 0 ? s->amb_sky : s->amb_ground; }

/* ---------------------------------------------------------------- density */

/* Trilinear density between voxel centres; voxels outside the grid count as zero. */
static double vol_density(const ref_vol *v, double ux, double uy, double uz) {
    double fx = ux - 0.5, fy = uy - 0.5, fz = uz - 0.5;
    double flx = floor(fx), fly = floor(fy), flz = floor(fz);
    int ix = (int)flx, iy = (int)fly, iz = (int)flz;
    double ax = fx - flx, ay = fy - fly, az = fz - flz;
    const int nx = v->n[0], ny = v->n[1], nz = v->n[2];
    if (ix >= 0 && iy >= 0 && iz >= 0 && ix + 1 < nx && iy + 1 < ny && iz + 1 < nz) {
        const float *p = v->rho + (size_t)ix + (size_t)nx * ((size_t)iy + (size_t)ny * (size_t)iz);
        size_t sy = (size_t)nx, sz = (size_t)nx * (size_t)ny;
        double c00 = p[0] + ax * (p[1] - p[0]);
        double c10 = p[sy] + ax * (p[sy + 1] - p[sy]);
        double c01 = p[sz] + ax * (p[sz + 1] - p[sz]);
        double c11 = p[sz + sy] + ax * (p[sz + sy + 1] - p[sz + sy]);
        double c0 = c00 + ay * (c10 - c00), c1 = c01 + ay * (c11 - c01);
        return c0 + az * (c1 - c0);
    }
    double sum = 0;
    for (int k = 0; k < 8; k++) {
        int x = ix + (k & 1), y = iy + ((k >> 1) & 1), z = iz + ((k >> 2) & 1);
        if (x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz) continue;
        double w = ((k & 1) ? ax : 1 - ax) * (((k >> 1) & 1) ? ay : 1 - ay) * (((k >> 2) & 1) ? az : 1 - az);
        sum += w * v->rho[(size_t)x + (size_t)nx * ((size_t)y + (size_t)ny * (size_t)z)];
    }
    return sum;
}

/* ---------------------------------------------------------------- ray setup */

/* A ray in one cloud's grid: u(t) = u0 + gd·t (voxels), t in world metres, clipped to [t0, t1]. */
typedef struct vol_ray {
    double u0[3], gd[3];
    double t0, t1;
} vol_ray;

/* Transform a world ray into the grid of v and clip it to the support of the trilinear density,
 * [−½, n + ½]³ (the same as cu_grid_sample), and to t >= tmin.
 * Returns false when the ray misses it. */
static bool vol_ray_make(const ref_vol *v, cu_v3 o, cu_v3 d, double tmin, vol_ray *r) {
    cu_v3 ol = cu_ref_yaw_invert(cu_v3_sub(o, v->pos), v->cy, v->sy);
    cu_v3 dl = cu_ref_yaw_invert(d, v->cy, v->sy);
    double oo[3] = {ol.x, ol.y, ol.z}, dd[3] = {dl.x, dl.y, dl.z};
    double t0 = tmin, t1 = REF_INF;
    for (int a = 0; a < 3; a++) {
        r->u0[a] = (oo[a] - v->origin[a]) * v->inv_voxel;
        r->gd[a] = dd[a] * v->inv_voxel;
        double lo = -0.5, hi = (double)v->n[a] + 0.5;
        if (fabs(r->gd[a]) < 1e-300) {
            if (r->u0[a] < lo || r->u0[a] > hi) return false;
            continue;
        }
        double ta = (lo - r->u0[a]) / r->gd[a], tb = (hi - r->u0[a]) / r->gd[a];
        if (ta > tb) { double x = ta; ta = tb; tb = x; }
        if (ta > t0) t0 = ta;
        if (tb < t1) t1 = tb;
    }
    if (!(t0 < t1) || !(t1 < REF_INF)) return false; /* also rejects a NaN direction */
    r->t0 = t0;
    r->t1 = t1;
    return true;
}

/* ---------------------------------------------------------------- majorant walker */

typedef struct walker {
    const ref_vol *v;
    vol_ray r;
    int b[3], step[3];
    double tmax[3], tdelta[3];
    double t;          /* current position along the ray */
    double seg_end;    /* end of the current block segment */
    double sigma_bar;  /* β·majorant of the current block (1/m) */
    double maj;        /* majorant density of the current block */
    bool done;
} walker;

static void walker_load_block(walker *w) {
    const ref_vol *v = w->v;
    w->maj = v->maj[(size_t)w->b[0] + (size_t)v->nb[0] * ((size_t)w->b[1] + (size_t)v->nb[1] * (size_t)w->b[2])];
    w->sigma_bar = v->beta * w->maj;
    double e = w->tmax[0];
    if (w->tmax[1] < e) e = w->tmax[1];
    if (w->tmax[2] < e) e = w->tmax[2];
    if (w->r.t1 < e) e = w->r.t1;
    w->seg_end = e;
}

static void walker_init(walker *w, const ref_vol *v, const vol_ray *r) {
    w->v = v;
    w->r = *r;
    w->t = r->t0;
    w->done = false;
    double B = (double)v->B;
    for (int a = 0; a < 3; a++) {
        double u = r->u0[a] + r->gd[a] * r->t0;
        int b = (int)floor(u / B);
        if (b < 0) b = 0;
        if (b >= v->nb[a]) b = v->nb[a] - 1;
        w->b[a] = b;
        if (r->gd[a] > 0) {
            w->step[a] = 1;
            w->tmax[a] = ((b + 1) * B - r->u0[a]) / r->gd[a];
            w->tdelta[a] = B / r->gd[a];
        } else if (r->gd[a] < 0) {
            w->step[a] = -1;
            w->tmax[a] = (b * B - r->u0[a]) / r->gd[a];
            w->tdelta[a] = -B / r->gd[a];
        } else {
            w->step[a] = 0;
            w->tmax[a] = REF_INF;
            w->tdelta[a] = REF_INF;
        }
        /* A start in the half-voxel rim beyond the outer block face, heading outward: the face is
         * behind the ray, and it stays in the (clamped) boundary block until it leaves at t1. */
        if (w->tmax[a] < r->t0 && ((w->step[a] < 0 && b == 0) || (w->step[a] > 0 && b == v->nb[a] - 1)))
            w->tmax[a] = REF_INF;
    }
    walker_load_block(w);
}

/* Move to the next block; false when the ray leaves the grid. */
static bool walker_next_block(walker *w) {
    if (w->seg_end >= w->r.t1) {
        w->done = true;
        return false;
    }
    int a = 0;
    if (w->tmax[1] < w->tmax[a]) a = 1;
    if (w->tmax[2] < w->tmax[a]) a = 2;
    if (w->seg_end > w->t) w->t = w->seg_end; /* never step back along the ray */
    w->b[a] += w->step[a];
    if (w->b[a] < 0 || w->b[a] >= w->v->nb[a]) {
        /* Past the last block face but still inside the half-voxel rim of the trilinear support:
         * the boundary block's majorant covers the rim, so stay there until t1. */
        w->b[a] -= w->step[a];
        w->tmax[a] = REF_INF;
    } else {
        w->tmax[a] += w->tdelta[a];
    }
    walker_load_block(w);
    return true;
}

/* Consume optical depth `tau` (against the majorant) from the current position; returns the
 * tentative collision distance, or REF_INF when the ray leaves the grid first. */
static double walker_advance(walker *w, double tau) {
    if (w->done) return REF_INF;
    for (;;) {
        double len = w->seg_end - w->t;
        if (len > 0 && w->sigma_bar > 0) {
            double dt = w->sigma_bar * len;
            if (dt >= tau) {
                w->t += tau / w->sigma_bar;
                if (w->t > w->seg_end) w->t = w->seg_end;
                return w->t;
            }
            tau -= dt;
        }
        if (!walker_next_block(w)) return REF_INF;
    }
}

/* Density at the walker's current position. */
static double walker_density(const walker *w) {
    const vol_ray *r = &w->r;
    return vol_density(w->v, r->u0[0] + r->gd[0] * w->t, r->u0[1] + r->gd[1] * w->t, r->u0[2] + r->gd[2] * w->t);
}

static double exp_sample(cu_rng *rng) {
    return -log(1.0 - cu_rng_f64(rng)); /* 1 − ξ ∈ (0, 1] */
}

/* ---------------------------------------------------------------- transmittance */

/* Ratio tracking through every cloud; roulette once the estimate is small. */
static double transmittance(const cu_ref_scene *s, cu_v3 o, cu_v3 d, cu_rng *rng) {
    double T = 1.0;
    for (int k = 0; k < s->count; k++) {
        vol_ray r;
        if (!vol_ray_make(&s->vols[k], o, d, 0.0, &r)) continue;
        walker w;
        walker_init(&w, &s->vols[k], &r);
        for (;;) {
            double t = walker_advance(&w, exp_sample(rng));
            if (t == REF_INF) break;
            double rho = walker_density(&w);
            T *= 1.0 - rho / w.maj;
            if (T < 0.1) {
                if (T <= 0.0) return 0.0;
                if (cu_rng_f64(rng) >= 0.5) return 0.0;
                T *= 2.0;
            }
        }
    }
    return T;
}

double cu_ref_transmittance(const cu_ref_scene *s, cu_v3 origin, cu_v3 dir, cu_rng *rng) {
    return transmittance(s, origin, cu_v3_norm(dir), rng);
}

/* ---------------------------------------------------------------- free flight */

#define REF_STACK_VOLS 16

typedef struct flight {
    walker *w;
    double *next;
    int n;
    walker w_stack[REF_STACK_VOLS];
    double next_stack[REF_STACK_VOLS];
} flight;

/* Delta tracking over all clouds. Returns the index of the cloud with the real collision and its
 * distance, or -1 when the ray escapes. */
static int free_flight(const cu_ref_scene *s, cu_v3 o, cu_v3 d, cu_rng *rng, flight *f, double *t_out) {
    f->n = 0;
    for (int k = 0; k < s->count; k++) {
        vol_ray r;
        if (!vol_ray_make(&s->vols[k], o, d, 0.0, &r)) continue;
        walker_init(&f->w[f->n], &s->vols[k], &r);
        f->next[f->n] = walker_advance(&f->w[f->n], exp_sample(rng));
        f->n++;
    }
    for (;;) {
        int best = -1;
        double bt = REF_INF;
        for (int i = 0; i < f->n; i++)
            if (f->next[i] < bt) {
                bt = f->next[i];
                best = i;
            }
        if (best < 0) return -1;
        walker *w = &f->w[best];
        double rho = walker_density(w);
        if (cu_rng_f64(rng) * w->maj < rho) {
            *t_out = bt;
            return (int)(w->v - s->vols);
        }
        f->next[best] = walker_advance(w, exp_sample(rng));
    }
}

/* ---------------------------------------------------------------- the path */

/* The path. Next-event estimation with a peaked phase function (CS g = 0.85: p(1) ≈ 90) is
 * heavy-tailed: the NEE at vertex k weighs p(L·d_k), and d_k was drawn from the phase at vertex
 * k−1 without regard to the sun, so the rare paths that happen to run along L carry the sun's
 * forward-scattered light in a few huge samples. Two unbiased remedies, each optional
 * (cu_ref_estimator), with pa = p_{k−1}(d_{k−1}·d) and pb = p_{k−1}(L·d) for a direction d out of
 * vertex k−1 (ε = the guide fraction):
 *   guiding: the continuation is drawn from the mixture m = (1−ε)·pa + ε·pb (with probability ε
 *     from the phase lobe about L instead of about d_{k−1}) and the weight takes pa/m ≤ 1/(1−ε),
 *     so paths explore the forward-scattered beam often instead of rarely;
 *   two-sample MIS: besides the continuation (pdf m), one extra direction is drawn from pb and
 *     given one free flight and an NEE; the balance heuristic weighs the continuation's NEE by
 *     m/(m + pb) and the extra one by pa/(m + pb)·(1/pb·pb), so a contribution is bounded by about
 *     min(pa, pb).
 * Isotropic scattering needs neither (pa = pb = 1), nor does the first vertex (the camera ray is
 * fixed). */
static void trace(const cu_ref_scene *s, cu_v3 o, cu_v3 d, cu_rng *rng, flight *f, double *radiance) {
    double L = 0.0, w = 1.0;
    int order = 0;
    bool has_prev = false;   /* d was sampled at a vertex whose m and pb are known */
    double m_prev = 1, pb_prev = 0;
    const double inv4pi = 1.0 / (4.0 * CU_PI);
    const double eps = s->guide;
    const bool amb = s->amb_sky > 0 || s->amb_ground > 0;
    for (;;) {
        double t;
        int k = free_flight(s, o, d, rng, f, &t);
        if (k < 0) {
            /* escaped: after a scattering it carries the ambient radiance of where it goes; the
             * direction was drawn from the phase (weight w includes any guiding ratio pa/m), so
             * this is the unbiased estimate of ∫p·L_env·T, no MIS needed for a smooth light */
            if (amb && order > 0) L += w * ambient_seen(s, d);
            break;
        }
        const ref_vol *v = &s->vols[k];
        cu_v3 x = cu_v3_add(o, cu_v3_scale(d, t));
        order++;
        w *= v->albedo;
        if (w <= 0) break;
        if (s->sun_visible) {
            double p = cu_phase_eval_exact(v->phase.model, v->phase.g, cu_v3_dot(s->sun, d));
            double mis = has_prev && s->two_sample ? m_prev / (m_prev + pb_prev) : 1.0;
            double T = transmittance(s, x, s->sun, rng);
            L += w * T * p * inv4pi * mis;
        }
        if (s->max_order > 0 && order >= s->max_order) {
            /* the last allowed scattering still sees the ambient light: one more flight, counted
             * only if it escapes (a collision would be one order too many) */
            if (amb) {
                cu_v3 de = cu_phase_sample(&v->phase, d, rng);
                double te;
                if (free_flight(s, x, de, rng, f, &te) < 0) L += w * ambient_seen(s, de);
            }
            break;
        }
        /* Roulette: keep the weight near 1 (analog absorption when ω < 1); very long ω = 1 walks
         * also pay a small survival toll, divided back out. */
        double q = w < 1.0 ? w : 1.0;
        if (order > 256 && q > 0.9) q = 0.9;
        if (q < 1.0) {
            if (cu_rng_f64(rng) >= q) break;
            w /= q;
        }
        bool peaked = s->sun_visible && v->phase.model != CU_PHASE_ISOTROPIC;
        const int pm = v->phase.model;
        const double pg = v->phase.g;
        if (peaked && s->two_sample) {
            cu_v3 db = cu_phase_sample(&v->phase, s->sun, rng);
            double tb;
            int kb = free_flight(s, x, db, rng, f, &tb);
            if (kb >= 0) {
                const ref_vol *vb = &s->vols[kb];
                cu_v3 xb = cu_v3_add(x, cu_v3_scale(db, tb));
                double pa = cu_phase_eval_exact(pm, pg, cu_v3_dot(d, db));
                double pb = cu_phase_eval_exact(pm, pg, cu_v3_dot(s->sun, db));
                double m = (1 - eps) * pa + eps * pb;
                double p = cu_phase_eval_exact(vb->phase.model, vb->phase.g, cu_v3_dot(s->sun, db));
                double T = transmittance(s, xb, s->sun, rng);
                L += w * vb->albedo * T * p * inv4pi * pa / (m + pb);
            }
        }
        cu_v3 dn;
        if (peaked && eps > 0) {
            dn = cu_phase_sample(&v->phase, cu_rng_f64(rng) < eps ? s->sun : d, rng);
            double pa = cu_phase_eval_exact(pm, pg, cu_v3_dot(d, dn));
            double pb = cu_phase_eval_exact(pm, pg, cu_v3_dot(s->sun, dn));
            m_prev = (1 - eps) * pa + eps * pb;
            pb_prev = pb;
            w *= pa / m_prev;
        } else {
            dn = cu_phase_sample(&v->phase, d, rng);
            if (peaked && s->two_sample) {
                m_prev = cu_phase_eval_exact(pm, pg, cu_v3_dot(d, dn));
                pb_prev = cu_phase_eval_exact(pm, pg, cu_v3_dot(s->sun, dn));
            }
        }
        has_prev = peaked;
        d = dn;
        o = x;
    }
    *radiance = L;
}

static void flight_begin(flight *f, int count) {
    if (count <= REF_STACK_VOLS) {
        f->w = f->w_stack;
        f->next = f->next_stack;
    } else {
        f->w = malloc(sizeof(walker) * (size_t)count);
        f->next = malloc(sizeof(double) * (size_t)count);
        if (!f->w || !f->next) {
            free(f->w);
            free(f->next);
            f->w = NULL;
            f->next = NULL;
        }
    }
}

static void flight_end(flight *f) {
    if (f->w && f->w != f->w_stack) {
        free(f->w);
        free(f->next);
    }
}

void cu_ref_trace(const cu_ref_scene *s, cu_v3 origin, cu_v3 dir, cu_rng *rng, double *radiance,
                  double *transmittance_out) {
    dir = cu_v3_norm(dir);
    if (radiance) {
        flight f;
        flight_begin(&f, s->count);
        if (!f.w) {
            *radiance = 0; /* out of memory for a ray through > 16 clouds; cu_ref_render pre-checks */
        } else {
            trace(s, origin, dir, rng, &f, radiance);
        }
        flight_end(&f);
    }
    if (transmittance_out) *transmittance_out = transmittance(s, origin, dir, rng);
}

double cu_ref_extinction(const cu_ref_scene *s, cu_v3 p) {
    double sum = 0;
    for (int k = 0; k < s->count; k++) {
        const ref_vol *v = &s->vols[k];
        cu_v3 l = cu_ref_yaw_invert(cu_v3_sub(p, v->pos), v->cy, v->sy);
        double u[3] = {(l.x - v->origin[0]) * v->inv_voxel, (l.y - v->origin[1]) * v->inv_voxel,
                       (l.z - v->origin[2]) * v->inv_voxel};
        if (!(u[0] > -0.5 && u[1] > -0.5 && u[2] > -0.5 && u[0] < v->n[0] + 0.5 && u[1] < v->n[1] + 0.5 &&
              u[2] < v->n[2] + 0.5))
            continue;
        sum += v->beta * vol_density(v, u[0], u[1], u[2]);
    }
    return sum;
}

cu_v3 cu_ref_sun(const cu_ref_scene *s, bool *visible) {
    if (visible) *visible = s->sun_visible;
    return s->sun;
}

/* ---------------------------------------------------------------- scene */

static cu_status build_majorant(ref_vol *v, int B, cu_error *err) {
    v->B = B;
    for (int a = 0; a < 3; a++) v->nb[a] = (v->n[a] + B - 1) / B;
    size_t nb = (size_t)v->nb[0] * (size_t)v->nb[1] * (size_t)v->nb[2];
    v->maj = calloc(nb, sizeof(float));
    if (!v->maj) {
        cu_error_set(err, CU_EXIT_IO, "reference: out of memory for the majorant grid");
        return CU_EXIT_IO;
    }
    for (int bz = 0; bz < v->nb[2]; bz++)
        for (int by = 0; by < v->nb[1]; by++)
            for (int bx = 0; bx < v->nb[0]; bx++) {
                int lo[3] = {bx * B - 1, by * B - 1, bz * B - 1};
                int hi[3] = {(bx + 1) * B, (by + 1) * B, (bz + 1) * B};
                for (int a = 0; a < 3; a++) {
                    if (lo[a] < 0) lo[a] = 0;
                    if (hi[a] > v->n[a] - 1) hi[a] = v->n[a] - 1;
                }
                float m = 0;
                for (int z = lo[2]; z <= hi[2]; z++)
                    for (int y = lo[1]; y <= hi[1]; y++)
                        for (int x = lo[0]; x <= hi[0]; x++) {
                            float r = v->rho[(size_t)x + (size_t)v->n[0] * ((size_t)y + (size_t)v->n[1] * (size_t)z)];
                            if (r > m) m = r;
                        }
                v->maj[(size_t)bx + (size_t)v->nb[0] * ((size_t)by + (size_t)v->nb[1] * (size_t)bz)] = m;
            }
    return 0;
}

void cu_ref_scene_destroy(cu_ref_scene *s) {
    if (!s) return;
    for (int k = 0; k < s->count; k++) {
        free(s->vols[k].maj);
        cu_phase_fini(&s->vols[k].phase);
    }
    free(s->vols);
    free(s);
}

cu_status cu_ref_scene_make(cu_ref_scene **out, const cu_ref_desc *d, cu_error *err) {
    *out = NULL;
    if (d->cloud_count < 0 || (d->cloud_count > 0 && !d->clouds)) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: clouds: %d clouds but no array", d->cloud_count);
        return CU_EXIT_INPUT;
    }
    int B = d->block ? d->block : 8;
    if (B < 1 || B > 64) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: block: %d is not in [1, 64]", B);
        return CU_EXIT_INPUT;
    }
    if (d->max_order < 0) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: max_order: %d must be >= 0", d->max_order);
        return CU_EXIT_INPUT;
    }
    cu_v3 sun = cu_v3_from(d->sun_dir);
    double sl = cu_v3_len(sun);
    if (!(sl > 0) || !isfinite(sl)) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: sun.direction: must be a finite non-zero vector");
        return CU_EXIT_INPUT;
    }
    cu_ref_scene *s = calloc(1, sizeof *s);
    if (!s) {
        cu_error_set(err, CU_EXIT_IO, "reference: out of memory");
        return CU_EXIT_IO;
    }
    s->sun = cu_v3_scale(sun, 1.0 / sl);
    s->sun_visible = s->sun.y > 0;
    memcpy(s->irradiance, d->irradiance, sizeof s->irradiance);
    s->max_order = d->max_order;
    if (!(d->ambient_sky >= 0 && d->ambient_ground >= 0) || !isfinite(d->ambient_sky) || !isfinite(d->ambient_ground)) {
        free(s);
        cu_error_set(err, CU_EXIT_INPUT, "reference: ambient radiances must be finite and >= 0");
        return CU_EXIT_INPUT;
    }
    s->amb_sky = d->ambient_sky;
    s->amb_ground = d->ambient_ground;
    if (d->estimator < 0 || d->estimator > CU_REF_ESTIMATOR_GUIDED_MIS) {
        free(s);
        cu_error_set(err, CU_EXIT_INPUT, "reference: estimator: %d is unknown", d->estimator);
        return CU_EXIT_INPUT;
    }
    if (!(d->guide >= 0 && d->guide < 1)) {
        free(s);
        cu_error_set(err, CU_EXIT_INPUT, "reference: guide: %g must lie in [0, 1)", d->guide);
        return CU_EXIT_INPUT;
    }
    int est = d->estimator == CU_REF_ESTIMATOR_DEFAULT ? CU_REF_ESTIMATOR_BEST : d->estimator;
    s->two_sample = est == CU_REF_ESTIMATOR_MIS || est == CU_REF_ESTIMATOR_GUIDED_MIS;
    s->guide = est == CU_REF_ESTIMATOR_GUIDED || est == CU_REF_ESTIMATOR_GUIDED_MIS ? (d->guide > 0 ? d->guide : 0.25) : 0.0;
    s->vols = calloc(d->cloud_count > 0 ? (size_t)d->cloud_count : 1, sizeof(ref_vol));
    if (!s->vols) {
        free(s);
        cu_error_set(err, CU_EXIT_IO, "reference: out of memory");
        return CU_EXIT_IO;
    }
    for (int k = 0; k < d->cloud_count; k++) {
        const cu_ref_cloud_desc *c = &d->clouds[k];
        ref_vol *v = &s->vols[k];
        const cu_grid *g = c->grid;
        cu_status st = CU_EXIT_INPUT;
        if (!g || !g->density || g->nx < 1 || g->ny < 1 || g->nz < 1 || !(g->voxel > 0) || !isfinite(g->voxel)) {
            cu_error_set(err, CU_EXIT_INPUT, "reference: clouds[%d].grid: missing or empty", k);
            goto fail;
        }
        double beta = c->extinction == 0 ? 0.01 : c->extinction;
        if (!(beta > 0) || !isfinite(beta)) {
            cu_error_set(err, CU_EXIT_INPUT, "reference: clouds[%d].extinction: %g must be > 0", k, c->extinction);
            goto fail;
        }
        if (!(c->albedo >= 0 && c->albedo <= 1)) {
            cu_error_set(err, CU_EXIT_INPUT, "reference: clouds[%d].albedo: %g must lie in [0, 1]", k, c->albedo);
            goto fail;
        }
        if (!isfinite(c->yaw) || !isfinite(c->position[0]) || !isfinite(c->position[1]) || !isfinite(c->position[2])) {
            cu_error_set(err, CU_EXIT_INPUT, "reference: clouds[%d].position/yaw: must be finite", k);
            goto fail;
        }
        size_t nv = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
        for (size_t i = 0; i < nv; i++)
            if (!(g->density[i] >= 0 && g->density[i] < 1e30f)) {
                cu_error_set(err, CU_EXIT_INPUT, "reference: clouds[%d].grid: density %g at voxel %zu is not finite and >= 0", k,
                             (double)g->density[i], i);
                goto fail;
            }
        cu_phase_desc pd = c->phase;
        pd.table_size = 0;
        st = cu_phase_init(&v->phase, &pd, err);
        if (st) goto fail;
        s->count = k + 1; /* from here destroy releases this cloud */
        v->rho = g->density;
        v->n[0] = g->nx;
        v->n[1] = g->ny;
        v->n[2] = g->nz;
        v->inv_voxel = 1.0 / g->voxel;
        memcpy(v->origin, g->origin, sizeof v->origin);
        v->cy = cos(c->yaw * CU_DEG);
        v->sy = sin(c->yaw * CU_DEG);
        v->pos = cu_v3_from(c->position);
        v->beta = beta;
        v->albedo = c->albedo;
        st = build_majorant(v, B, err);
        if (st) goto fail;
        continue;
    fail:
        cu_ref_scene_destroy(s);
        return st;
    }
    s->count = d->cloud_count;
    *out = s;
    return 0;
}

/* ---------------------------------------------------------------- image */

typedef struct render_ctx {
    const cu_ref_scene *s;
    const cu_ref_render_desc *d;
    cu_camera cam;
    int s_begin, s_end;      /* sample indices of this pass */
    double *sum, *sum2, *asum, *asum2; /* per pixel */
    double *scratch;
    int oom;                 /* set by a row that could not allocate (never for <= 16 clouds) */
} render_ctx;

static void render_row(void *vctx, int row, int thread) {
    (void)thread;
    render_ctx *c = vctx;
    const cu_ref_scene *s = c->s;
    flight f;
    flight_begin(&f, s->count);
    if (!f.w) {
        c->oom = 1;
        return;
    }
    int w = c->cam.width;
    for (int x = 0; x < w; x++) {
        size_t p = (size_t)row * (size_t)w + (size_t)x;
        cu_v3 dir = cu_camera_ray(&c->cam, x + 0.5, row + 0.5);
        double sum = 0, sum2 = 0, asum = 0, asum2 = 0;
        for (int k = c->s_begin; k < c->s_end; k++) {
            cu_rng rng = cu_rng_seed(cu_hash3(c->d->seed, (uint64_t)p, (uint64_t)k), 0x5EFu);
            double L;
            trace(s, c->cam.eye, dir, &rng, &f, &L);
            double a = 1.0 - transmittance(s, c->cam.eye, dir, &rng);
            sum += L;
            sum2 += L * L;
            asum += a;
            asum2 += a * a;
        }
        c->sum[p] += sum;
        c->sum2[p] += sum2;
        c->asum[p] += asum;
        c->asum2[p] += asum2;
    }
    flight_end(&f);
}

/* Standard error of a mean from its sums (0 with fewer than two samples). */
static double std_err(double sum, double sum2, int n) {
    if (n < 2) return 0;
    double m = sum / n;
    double var = (sum2 - n * m * m) / (n - 1);
    return var > 0 ? sqrt(var / n) : 0;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* The error measures of cu_ref_image; `scratch` holds np doubles. */
static void measure(const render_ctx *c, size_t np, int n, cu_ref_image *img, double *scratch) {
    double cs = 0, cse2 = 0, as = 0, ase2 = 0;
    int cn = 0;
    for (size_t p = 0; p < np; p++) {
        double m = c->sum[p] / n, se = std_err(c->sum[p], c->sum2[p], n);
        as += m;
        ase2 += se * se;
        if (c->asum[p] / n >= 0.01) {
            cs += m;
            cse2 += se * se;
            scratch[cn++] = m > 0 ? se / m : (se > 0 ? 1e300 : 0);
        }
    }
    img->cloud_pixels = cn;
    img->mean_radiance = cn ? cs / cn : 0;
    img->rel_rms = cs > 0 ? sqrt(cse2 / cn) / (cs / cn) : 0;
    img->rel_mean = as > 0 ? sqrt(ase2) / as : 0;
    if (cn) {
        qsort(scratch, (size_t)cn, sizeof(double), cmp_double);
        img->rel_median = scratch[cn / 2];
    } else {
        img->rel_median = 0;
    }
}

void cu_ref_image_free(cu_ref_image *img) {
    free(img->radiance);
    free(img->alpha);
    free(img->stderr_rgb);
    free(img->alpha_stderr);
    memset(img, 0, sizeof *img);
}

cu_status cu_ref_render(const cu_ref_scene *s, const cu_ref_render_desc *d, cu_ref_image *out, cu_error *err) {
    memset(out, 0, sizeof *out);
    if (d->width < 1 || d->height < 1 || d->width > 16384 || d->height > 16384) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: --size: %dx%d is out of range", d->width, d->height);
        return CU_EXIT_INPUT;
    }
    if (d->spp < 1) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: --spp: %d must be >= 1", d->spp);
        return CU_EXIT_INPUT;
    }
    if (!(d->fov > 0 && d->fov < 180)) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: --fov: %g must lie in (0, 180)", d->fov);
        return CU_EXIT_INPUT;
    }
    if (d->target_metric != CU_REF_TARGET_MEAN && d->target_metric != CU_REF_TARGET_RMS) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: target_metric: %d is unknown", d->target_metric);
        return CU_EXIT_INPUT;
    }
    if (!(d->target_error >= 0)) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: --target-error: %g must be >= 0", d->target_error);
        return CU_EXIT_INPUT;
    }
    cu_v3 eye = cu_v3_from(d->eye), look = cu_v3_from(d->look);
    if (cu_v3_len(cu_v3_sub(look, eye)) <= 0) {
        cu_error_set(err, CU_EXIT_INPUT, "reference: --look: must differ from --eye");
        return CU_EXIT_INPUT;
    }
    size_t np = (size_t)d->width * (size_t)d->height;
    render_ctx c;
    memset(&c, 0, sizeof c);
    c.s = s;
    c.d = d;
    c.cam = cu_camera_look(eye, look, d->fov, d->width, d->height);
    c.sum = calloc(np, sizeof(double));
    c.sum2 = calloc(np, sizeof(double));
    c.asum = calloc(np, sizeof(double));
    c.asum2 = calloc(np, sizeof(double));
    c.scratch = calloc(np, sizeof(double));
    out->radiance = malloc(np * 3 * sizeof(float));
    out->alpha = malloc(np * sizeof(float));
    out->stderr_rgb = malloc(np * 3 * sizeof(float));
    out->alpha_stderr = malloc(np * sizeof(float));
    cu_status st = 0;
    if (!c.sum || !c.sum2 || !c.asum || !c.asum2 || !c.scratch || !out->radiance || !out->alpha || !out->stderr_rgb ||
        !out->alpha_stderr) {
        cu_error_set(err, CU_EXIT_IO, "reference: out of memory for a %dx%d image", d->width, d->height);
        st = CU_EXIT_IO;
        goto done;
    }
    out->width = d->width;
    out->height = d->height;
    int min_spp = d->min_spp > 0 ? d->min_spp : 16;
    double t_start = cu_wall_seconds();
    int taken = 0;
    for (;;) {
        int pass;
        if (d->target_error > 0) {
            pass = taken == 0 ? (min_spp < d->spp ? min_spp : d->spp) : taken; /* doubling */
            if (taken + pass > d->spp) pass = d->spp - taken;
        } else {
            pass = d->spp;
        }
        c.s_begin = taken;
        c.s_end = taken + pass;
        cu_parallel_for(d->height, d->threads, render_row, &c);
        if (c.oom) {
            cu_error_set(err, CU_EXIT_IO, "reference: out of memory for the ray's cloud list");
            st = CU_EXIT_IO;
            goto done;
        }
        taken += pass;
        out->passes++;
        measure(&c, np, taken, out, c.scratch);
        double el = cu_wall_seconds() - t_start;
        if (!d->quiet)
            CU_INFO("REFERENCE", "pass %d: %d spp, rel_mean %.5f, rel_rms %.4f, rel_median %.4f, %.1f s", out->passes,
                    taken, out->rel_mean, out->rel_rms, out->rel_median, el);
        if (d->target_error <= 0 || taken >= d->spp) break;
        double e = d->target_metric == CU_REF_TARGET_RMS ? out->rel_rms : out->rel_mean;
        if (taken >= min_spp && e <= d->target_error) break;
    }
    out->seconds = cu_wall_seconds() - t_start;
    out->spp = taken;
    out->samples = (long long)taken * (long long)np;
    out->samples_per_second = out->seconds > 0 ? (double)out->samples / out->seconds : 0;
    for (size_t p = 0; p < np; p++) {
        double m = c.sum[p] / taken, se = std_err(c.sum[p], c.sum2[p], taken);
        double am = c.asum[p] / taken, ase = std_err(c.asum[p], c.asum2[p], taken);
        for (int ch = 0; ch < 3; ch++) {
            out->radiance[p * 3 + (size_t)ch] = (float)(m * s->irradiance[ch]);
            out->stderr_rgb[p * 3 + (size_t)ch] = (float)(se * fabs(s->irradiance[ch]));
        }
        out->alpha[p] = (float)am;
        out->alpha_stderr[p] = (float)ase;
    }
done:
    free(c.sum);
    free(c.sum2);
    free(c.asum);
    free(c.asum2);
    free(c.scratch);
    if (st) cu_ref_image_free(out);
    return st;
}
