/* pattern.h — the reference pattern of multiple scattering (paper §5.2, docs/contract.md §3.4).
 *
 * The paper precomputes, once per light direction, how much of the light singly scattered in a
 * voxel reaches each neighbour through further scatterings, and applies that "reference pattern"
 * everywhere as a convolution. Here the pattern is computed in a homogeneous medium of optical
 * thickness σ̄·h per voxel (σ̄ = β·ρ̄, ρ̄ a representative density) by a deterministic-seed Monte
 * Carlo with expected-value (track-length) tallies:
 *   frac[j][d] = F_j(d), j = 1..M−1: the fraction of the power scattered (once) in the source voxel
 *                whose j-th further flight ends in a collision inside the voxel at offset d
 *                (offsets within the ball |d| ≤ R), weighted by ω^(j−1) for the scatterings in
 *                between. Per order Σ_d F_j(d) ≤ ω·Σ_d F_(j−1)(d) ≤ 1 (energy is never created).
 *   weight[d]  = Σ_j F_j(d) / (4π·σ̄h): the convolution weight, so that
 *                ms(t) = h · Σ_d weight[d] · S(t − d),   S = σs·exp(−τ)  (1/m, per unit I0)
 *                is the isotropic in-scattered radiance of orders 2..M per unit I0 (light.h).
 * docs/light.md derives it and lists the approximations.
 */
#ifndef CU_PATTERN_H
#define CU_PATTERN_H

#include "cloud_light/phase.h"
#include "core/cmath.h"
#include "core/log.h"
#include "scene/scene.h"

#define CU_PATTERN_MAX_RADIUS 16
#define CU_PATTERN_MAX_ORDERS CU_BAKE_MAX_PATTERN_ORDERS /* scene/scene.h */
#define CU_PATTERN_DEFAULT_PHOTONS 16384

typedef struct cu_pattern_desc {
    cu_v3 sun_dir;         /* toward the sun, grid (= object) space; light propagates along −sun_dir */
    const cu_phase *phase; /* NULL: isotropic. Table mode is honoured (photon weights p_table/p) */
    double sigma_h;        /* σ̄·h: optical thickness of one voxel of the representative medium, >= 0 */
    double albedo;         /* ω in [0, 1] */
    int radius;            /* R in voxels, 1..CU_PATTERN_MAX_RADIUS */
    int orders;            /* M, 2..CU_PATTERN_MAX_ORDERS (M = 1 needs no pattern) */
    int photons;           /* 0: CU_PATTERN_DEFAULT_PHOTONS */
    int threads;           /* <= 0: all cores; the result does not depend on it */
    unsigned seed;         /* 0: the fixed default seed */
} cu_pattern_desc;

typedef struct cu_pattern {
    int radius, orders, count; /* count offsets, all with |d| <= R, sorted by (dz, dy, dx) */
    double sigma_h;
    int *offset;               /* 3·count: dx, dy, dz (owned) */
    double *frac;              /* (orders − 1)·count: F_j(d) at [(j − 1)·count + i] (owned) */
    float *weight;             /* count (owned) */
} cu_pattern;

cu_status cu_pattern_make(const cu_pattern_desc *d, cu_pattern *p, cu_error *err);
void cu_pattern_free(cu_pattern *p);
/* Σ_d F_j(d) for one order j in 1..M−1 (0 otherwise). */
double cu_pattern_order_sum(const cu_pattern *p, int j);

#endif
