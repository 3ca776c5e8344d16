/* phase.h — phase functions (docs/contract.md §3.3, paper §5.2: Cornette–Shanks [Corne92]).
 *
 * All are normalised so that (1/4π)∫ p dΩ = 1, i.e. p(μ)/(4π) is a density over solid angle.
 * μ is the cosine between the incident propagation direction (−L for sunlight) and the
 * outgoing direction.
 *   Cornette–Shanks: p(μ) = 3(1−g²)/(2(2+g²)) · (1+μ²)/(1+g²−2gμ)^{3/2}
 *   Henyey–Greenstein: p(μ) = (1−g²)/(1+g²−2gμ)^{3/2}
 *   isotropic: p = 1
 * Table mode (the paper's cosine lookup table): `table_size` samples of p over θ ∈ [0°,180°],
 * linearly interpolated in θ. A 181-entry (1°) table is far too coarse for g ≥ 0.95 (the forward
 * peak is under a degree wide); cu_phase_table_error reports how far off a table is.
 */
#ifndef CU_PHASE_H
#define CU_PHASE_H

#include "core/cmath.h"
#include "core/log.h"
#include "core/rng.h"
#include "scene/scene.h"

typedef struct cu_phase {
    int model;        /* cu_phase_model */
    double g;
    int table_size;   /* 0 = exact */
    double *table;    /* owned; table_size entries over θ */
} cu_phase;

/* Validates (|g| < 1, table_size 0 or 2..1e6) and builds the table if asked. */
cu_status cu_phase_init(cu_phase *p, const cu_phase_desc *d, cu_error *err);
void cu_phase_fini(cu_phase *p);

double cu_phase_eval_exact(int model, double g, double mu);
/* Through the table when the phase has one, otherwise exact. */
double cu_phase_eval(const cu_phase *p, double mu);
/* Closed-form mean cosine <μ>: CS 3g(4+g²)/(5(2+g²)), HG g, isotropic 0. */
double cu_phase_mean_cosine(int model, double g);
/* The forward-peak fraction for delta-M scaling (docs/light.md §10): the phase function's second
 * Legendre moment χ2 = (1/2)∫ p(μ)·P2(μ) dμ when its mean cosine is > 0, else 0. HG g², CS
 * ((18/35)g⁴ + (16/7)g² + 1/5)/(2 + g²) (CS = (3/(2(2+g²)))(1+μ²)·HG and HG's moments are g^l),
 * isotropic 0. Clamped to the mean cosine, so the scaled g' = (<μ> − f)/(1 − f) is >= 0. */
double cu_phase_peak_fraction(int model, double g);
/* Truncation of the forward peak at cosine cut (docs/light.md §10): the peak p − p(cut) above the
 * cut, its share f = (1/2)∫_cut^1 (p(μ) − p(cut)) dμ of the scattering and its mean cosine *peak_cos;
 * the rest, p_c = min(p, p(cut)) above the cut, has mean cosine *rest_cos (of p_c/(1 − f)).
 * By the midpoint rule on θ (20000 steps). Isotropic or cut outside (−1, 1): f = 0. */
double cu_phase_truncation(int model, double g, double cut, double *peak_cos, double *rest_cos);
/* Sample an outgoing direction given the incident propagation direction `in` (unit), exactly
 * distributed as p/(4π) (CS by rejection from HG, acceptance (1+μ²)/2 ≥ 1/2). */
cu_v3 cu_phase_sample(const cu_phase *p, cu_v3 in, cu_rng *rng);
/* Sample μ only (exact for the model). */
double cu_phase_sample_mu(int model, double g, cu_rng *rng);
/* Largest relative error |p_table − p|/p over a fine θ sweep, and the error of the normalisation
 * integral of the tabled function. */
void cu_phase_table_error(const cu_phase *p, double *max_rel, double *norm_err);
/* (1/4π)∫ p dΩ by adaptive Simpson on θ (used by tests; tol is the absolute tolerance). */
double cu_phase_integrate(int model, double g, double tol, double *mean_cos);

/* Any unit vector perpendicular to n, and a frame (t, b, n). */
void cu_frame(cu_v3 n, cu_v3 *t, cu_v3 *b);

#endif
