/* photons.h — multiple scattering by photon tracing through the cloud itself (beyond SPEC §3,
 * opt-in: bake.ms_photons > 0; docs/light.md §9).
 *
 * The reference pattern (pattern.h) transports light through a homogeneous medium of the cloud's
 * mean density and stops at R voxels; in a thick cloud most of the light that leaves it has
 * scattered many times and far, and the pattern loses it (docs/light.md §7–8). This estimator
 * follows the singly scattered light through the actual density instead:
 *   - N photons are born where the sun's light scatters the first time: a cell is picked with
 *     probability ∝ its power P_c = σs,c·direct_c·V_c (stratified over the photon index), the
 *     position uniformly in the cell, the direction from the phase function about −L; each carries
 *     P/N, P = Σ P_c (per unit I0).
 *   - Free flights through the grid's cells, each of constant density (σt = β·ρ_c), exactly: the
 *     optical depth to the next collision is −ln u and the flight walks cell by cell (3-D DDA).
 *     At a collision the weight is multiplied by ω and a new direction is drawn from the phase
 *     function about the old one. A photon leaves when it exits the grid (outside is empty, and a
 *     straight line that leaves the box never re-enters it) or after its M-th scattering.
 *   - Track-length tally: a photon that has scattered m times adds w·ℓ to its cell for every piece
 *     ℓ of its flight; Σ w·ℓ / V_c is the fluence φ_c of orders 2..M's in-scattered light, and
 *     ms_c = φ_c / (4π) is the isotropic in-scattered radiance per unit I0 (light.h).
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

#define CU_PHOTONS_MAX 100000000
#define CU_PHOTONS_MAX_ORDERS 64

typedef struct cu_photons_desc {
    const cu_grid *grid;   /* cells of constant density (the coarse ms grid, or the voxels) */
    const float *direct;   /* the first scattering's source per cell: power σs·direct·V per unit I0
                              (exp(−τ) for the sun; 4π·J for ambient light, J its singly scattered radiance) */
    cu_v3 sun_dir;         /* unit, toward the sun, grid space */
    bool isotropic_birth;  /* first directions isotropic (ambient light) instead of the phase about −L */
    const cu_phase *phase; /* NULL: isotropic */
    double extinction;     /* β, 1/m */
    double albedo;         /* ω */
    int orders;            /* M >= 2: in-scattered light of orders 2..M */
    int photons;           /* N, 1..CU_PHOTONS_MAX */
    int threads;           /* <= 0: all cores; the result does not depend on it */
    unsigned seed;         /* 0: the fixed default */
} cu_photons_desc;

/* ms: one float per cell (overwritten). order_power (optional, M − 1 entries): the power per unit I0
 * scattered in order n = 2..M at [n − 2], so a caller can weight the orders' angular lobes. */
cu_status cu_photons_ms(const cu_photons_desc *d, float *ms, float *flux3, double *order_power, cu_error *err);

#endif
