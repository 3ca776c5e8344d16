/* photons.h — multiple scattering by photon tracing through the cloud itself (beyond the paper, docs/contract.md §3.8,
 * opt-in: bake.ms_photons > 0; docs/light.md §9).
 *
 * The reference pattern (pattern.h) transports light through a homogeneous medium of the cloud's
 * mean density and stops at R voxels; in a thick cloud most of the light that leaves it has
 * scattered many times and far, and the pattern loses it (docs/light.md §7–8). This estimator
 * follows the light through the actual density instead:
 *   - N photons enter from outside (CU_PHOTONS_FROM_SUN: the sun's beam across a disk of the grid's
 *     bounding sphere, low-discrepancy over the photon index; CU_PHOTONS_FROM_SKY: uniform sky and
 *     ground radiance, a random direction per photon), each carrying the power that enters divided
 *     by N, and their first collision is found by the same free flights (below), so the first
 *     scattering lies where it does even in optically thick cells; that collision scatters a new
 *     direction from the phase function and the photon goes on. (CU_PHOTONS_FROM_FIELD, for tests
 *     and callers with their own source: born already scattered, a cell picked ∝ σs·direct·V,
 *     stratified, the position uniform in it.)
 *   - Free flights through the grid's cells, each of constant density (σt = β·ρ_c), exactly: the
 *     optical depth to the next collision is −ln u and the flight walks cell by cell (3-D DDA).
 *     At a collision the weight is multiplied by ω and a new direction is drawn from the phase
 *     function about the old one. A photon leaves when it exits the grid (outside is empty, and a
 *     straight line that leaves the box never re-enters it) or after its M-th scattering.
 *   - Track-length tally: a photon that has scattered m >= 1 times adds w·ℓ to its cell for every
 *     piece ℓ of its flight; Σ w·ℓ / V_c is the fluence φ_c of orders 2..M's in-scattered light,
 *     and ms_c = φ_c / (4π) is the isotropic in-scattered radiance per unit I0 (light.h). The first
 *     flight (unscattered light) is not tallied: single scattering is the ray caster's.
 * Unbiased for the piecewise-constant medium up to order M (every order, every boundary, every
 * density variation), with noise ∝ 1/√N per cell. Deterministic: the photons are split into a
 * fixed number of chunks (from the cell count, never the thread count), photon k draws from the
 * stream (seed, k), and the chunks' tallies are summed in chunk order, so the result is the same
 * bytes for any thread count.
 */
#ifndef CU_PHOTONS_H
#define CU_PHOTONS_H

#include <stdbool.h>

#include "cloud_light/phase.h"
#include "cloud_model/cloud_model.h"
#include "core/cmath.h"
#include "core/log.h"
#include "scene/scene.h"

/* The limits the bake settings accept (scene/scene.h holds their one definition and the why). */
#define CU_PHOTONS_MAX CU_BAKE_MAX_PHOTONS
#define CU_PHOTONS_MAX_ORDERS CU_BAKE_MAX_PHOTON_ORDERS
#define CU_PHOTONS_MAX_SIDE CU_BAKE_MAX_PHOTON_SIDE

/* FIELD: born scattered, in proportion to `direct` (as the header describes); SUN: the sun's beam
 * enters from outside (irradiance 1 across the grid) and each photon's first collision is found by
 * the same free flights, so the first scattering lies where it does in the piecewise-constant
 * medium even when a cell is optically thick (then `direct` is not used); SKY: the same for a
 * uniform radiance from the sky and ground hemispheres (the ambient light). The first flight is not
 * tallied: single scattering is the ray caster's. */
typedef enum cu_photons_birth { CU_PHOTONS_FROM_FIELD = 0, CU_PHOTONS_FROM_SUN = 1, CU_PHOTONS_FROM_SKY = 2 } cu_photons_birth;

typedef struct cu_photons_desc {
    const cu_grid *grid;   /* cells of constant density (the coarse ms grid, or the voxels) */
    /* NULL, or the voxels whose trilinear density (between voxel centres, as the path tracer's:
     * reference.c vol_density) the photons then fly through instead of the cells' constant one: grid
     * cells of medium_f³ voxels, the same origin. Flights are then delta tracking against each cell's
     * majorant (the largest voxel within one of its voxels), the tallies stay per cell. Used for
     * optically thick clouds (docs/light.md §10 "Optically thick clouds"), where the edges' density
     * ramps, thinner than a cell, are where the light toward the sun comes through. */
    const cu_grid *medium;
    int medium_f;
    /* With medium and per-view tallies: NULL, or per view k the view's transmittance at the
     * medium's voxel centres (view_tau[k·voxels + i], exp(−τ) toward views[k]). The per-view
     * tallies are then taken where the view sees the cloud (docs/light.md §10 "Optically thick
     * clouds"): view_ms[k] is the cell's mean of ρ·T_k·J_k and view_skin[k] (written, nviews·cells
     * floats) the cell's mean of ρ·T_k, so that view_ms/view_skin is J_k weighted by how much of each
     * point the view sees; T_k is marched from the point through the trilinear density (photons.c
     * skin_weights), view_tau only says where it is negligible. */
    const float *view_tau;
    float *view_skin;
    const float *direct;   /* the first scattering's source per cell: power σs·direct·V per unit I0
                              (exp(−τ) for the sun; 4π·J for ambient light, J its singly scattered radiance) */
    cu_v3 sun_dir;         /* unit, toward the sun, grid space */
    int birth;             /* cu_photons_birth: where the photons start */
    double sky, ground;    /* CU_PHOTONS_FROM_SKY: uniform radiance (per unit I0) from y > 0 and y < 0 */
    const cu_phase *phase; /* NULL: isotropic */
    double extinction;     /* β, 1/m */
    double albedo;         /* ω */
    int orders;            /* M >= 2: in-scattered light of orders 2..M */
    int photons;           /* N, 1..CU_PHOTONS_MAX */
    int threads;           /* <= 0: all cores; the result does not depend on it */
    unsigned seed;         /* 0: the fixed default */
    /* > −1: scatter with the phase function truncated at this cosine, p_c(μ) = min(p(μ), p(cut))
     * for μ >= cut (renormalised; by rejection from p), the peak above it being carried by the
     * caller as unscattered light (delta-M by truncation, docs/light.md §10). 0 = off (so is any
     * value <= −1 or >= 1; a zero desc is off). Ignored without a phase function. */
    double cut;
    /* Per-view tallies (docs/light.md §10; 0 views = none): for each unit direction views[k] (from
     * the cloud toward an observer), the in-scattered radiance of orders 2..M toward it,
     * (1/V)·Σ w·ℓ·p(dir·views[k])/(4π) per cell (the track-length estimator with the phase
     * function toward that view, accumulated in float per chunk), written to
     * view_ms[k·cells + cell]; and the same with p = 1 in view_norm (ms, in the same arithmetic),
     * so that view_ms/view_norm is the angular factor. At most CU_PHOTONS_MAX_VIEWS. (A collision
     * estimator, one tally per flight, was measured noisier and no faster: docs/light.md §10.)
     * For a view more than 30° from the sunlight's direction −sun_dir, p's forward peak (above
     * p(20°)) is blurred on the sphere by a Gaussian of up to 15° (from 90° on): the same mean where
     * the light is smooth in angle, far less variance (photons.c ph_blur). */
    const cu_v3 *views;
    int nviews;
    /* NULL, or per view the observer's position (the grid's frame, metres): p is then taken toward
     * it from where each flight is (each flight's start, again every PH_VIEW_RELOOK cells along it),
     * p(dir·(eye − x)/|eye − x|), instead of along views[k] everywhere. */
    const cu_v3 *view_eyes;
    float *view_ms, *view_norm;
} cu_photons_desc;

#define CU_PHOTONS_MAX_VIEWS CU_BAKE_MAX_VIEW_TALLIES

/* ms: one float per cell (overwritten). order_power (optional, M − 1 entries): the power per unit I0
 * scattered in order n = 2..M at [n − 2], so a caller can weight the orders' angular lobes. */
cu_status cu_photons_ms(const cu_photons_desc *d, float *ms, float *flux3, double *order_power, cu_error *err);

#endif
