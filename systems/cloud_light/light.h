/* light.h — light transport inside a voxel cloud (paper §5.1–5.2, docs/contract.md §3).
 *
 * Given a density grid, the sun direction in object space and the cloud's optical parameters,
 * cu_light_compute fills a cu_light_field:
 *   direct[v] = exp(−τ(x_v))  with τ(x) = ∫0^∞ σt(x + sL) ds   (absorption, Eq. 1–2; I(x) = I0·direct)
 *   ms[v]     = J_ms(x_v)/I0: the isotropic in-scattered radiance of orders 2..M per unit I0,
 *               from the reference pattern convolved with σs·I (zero when M = 1)
 * so that the projection (raycast) evaluates, per unit I0,
 *   L = ∫ T(s)·σs(s)·[ direct(s)·p(μ)/(4π) + ms(s) ] ds ,  alpha = 1 − T(∞).
 * σt = β·ρ, σs = ω·σt. The sun below the horizon still gives a finite field (the light simply
 * arrives from below); the caller decides whether a sun under the horizon lights the cloud at all
 * (`sun_visible` false: direct and ms are zero everywhere).
 */
#ifndef CU_LIGHT_H
#define CU_LIGHT_H

#include <stdbool.h>

#include "cloud_light/phase.h"
#include "cloud_model/cloud_model.h"
#include "core/cmath.h"
#include "core/log.h"

typedef struct cu_light_params {
    cu_v3 sun_dir;        /* unit, object space, toward the sun */
    bool sun_visible;     /* false: no direct light (sun below the horizon) */
    double extinction;    /* β, 1/m */
    double albedo;        /* ω */
    const cu_phase *phase;
    int orders;           /* M >= 1 */
    int pattern_radius;   /* R in voxels >= 1 */
    int absorption;       /* cu_absorption_mode */
    int threads;          /* <= 0: all cores */
    /* Added by cloud_light (zero = default, so existing initialisers keep working): */
    double pattern_density; /* ρ̄ of the pattern's homogeneous medium; 0 = mean ρ of the non-empty voxels */
    int pattern_photons;    /* photons of the pattern's Monte Carlo; 0 = CU_PATTERN_DEFAULT_PHOTONS */
    int upstream_interp;    /* cu_upstream_interp: how the upstream mode interpolates τ (default clamped cubic) */
    int pattern_far_radius; /* 0 = off (the paper); > R: the pattern also covers R < |d| <= this, applied on
                               blocks of voxels (docs/light.md §3) — multiple scattering beyond R cheaply */
    /* Ambient light, beyond the paper, docs/contract.md §3.8 (0 = none, the paper's): a uniform radiance (per unit I0) of the
     * sky hemisphere (y > 0) and of the ground hemisphere (y < 0, the light the ground reflects),
     * singly scattered (docs/light.md §8). Object space = world space for y, so yaw does not
     * matter. Computed also when the sun is below the horizon. */
    double ambient_sky, ambient_ground;
    /* The ambient light split by source (docs/time_of_day.md §7; false: the sum above in `ambient`):
     * the sky's and the ground's parts are computed per unit radiance into ambient_sky_unit and
     * ambient_ground_unit whatever ambient_sky / ambient_ground say, so a caller scales them at
     * draw time. */
    bool ambient_split;
    /* Multiple scattering on a coarser grid, beyond the paper, docs/contract.md §3.8 (0 = off: the voxel grid's own): orders
     * 2..M are computed on cells of f×f×f voxels (f = ceil(longest side / ms_voxels)) — so a
     * pattern radius of R cells reaches f·R voxels — and interpolated back (docs/light.md §8). */
    int ms_voxels;
    /* Multiple scattering by photon tracing through the cloud's own density instead of the
     * reference pattern, beyond the paper, docs/contract.md §3.8 (0 = off: the pattern): this many photons, on the ms_voxels
     * grid when one is set, else on the voxels (photons.h, docs/light.md §9). */
    int ms_photons;
    /* With ms_photons: also each cell's net flux of the scattered light, so ms gets a first-order
     * angular term (cu_light_field.ms_dir; bake.ms_phase "flux", docs/light.md §9). */
    bool ms_flux;
    /* With ms_photons: delta-M scaling (docs/light.md §10; 0 = off, the photons scatter with the
     * phase function itself). The fraction f in [0, 1) of the phase function's forward peak is
     * treated as unscattered: `direct` is exp(−(1 − ω·f)·τ) (sunlight that went straight on or
     * scattered only into the peak, seen through the exact phase function by the ray caster), and
     * the photons carry the rest through the scaled medium of cu_light_delta_m. The bake sets
     * f = cu_phase_peak_fraction (bake.ms_peak "delta-m"). */
    double ms_peak;
    /* With ms_photons, instead of ms_peak: delta-M by truncation (docs/light.md §10; 0 = off): the
     * peak above this angle from the forward direction (degrees, (0, 90]), p − p(angle), is what
     * travels with the direct light (f = cu_phase_truncation); the photons scatter with the rest,
     * min(p, p(angle)), which is the phase function itself at every larger angle. */
    double ms_peak_angle;
    /* With ms_photons: per-view tallies (docs/light.md §10; 0 = none): for each of these unit
     * directions (object space, from the cloud toward an observer; at most CU_LIGHT_MAX_VIEWS) the
     * photons also tally the in-scattered radiance of orders 2..M toward it, weighted by the phase
     * function toward that view (cu_light_field.ms_view). Not with ms_peak / ms_peak_angle. */
    const cu_v3 *ms_views;
    int ms_view_count;
    /* NULL, or per view the observer's position (object space, metres, as the grid's origin): the
     * phase function is then taken toward the observer from where the light is, not along
     * ms_views[k] everywhere (a baked view is a perspective view from a few km; toward the sun the
     * in-scattered light changes across the cloud's ±10° of it: docs/light.md §10). */
    const cu_v3 *ms_view_eyes;
    /* NULL, or a field lit before on a grid of the same densities (a relight: the same voxel grid,
     * another sun): its ambient parts (ambient, ambient_*_unit) are copied instead of computed when
     * they were computed from the same inputs as this call's (cu_light_field.ambient_in): the same
     * bytes, since none of them depends on the sun. */
    const struct cu_light_field *ambient_from;
} cu_light_params;

#define CU_LIGHT_MAX_VIEWS CU_BAKE_MAX_VIEW_TALLIES

/* β·ρ·h of one voxel above which a cloud is optically thick (docs/light.md §10 "Optically thick
 * clouds"): the photons then fly through the voxels' trilinear density (photons.h medium) and the
 * ray caster takes its skin march (raycast.h cu_volume.thick). The default scene's largest is 0.19. */
#define CU_LIGHT_THICK_TAU 4.0

/* The similarity (delta-M) scaling of a medium of extinction sigma, albedo omega and a phase
 * function of mean cosine g1 whose forward peak fraction f is taken out: σ' = σ(1 − ωf),
 * ω' = ω(1 − f)/(1 − ωf), g' = (g1 − f)/(1 − f) (clamped to [0, 0.999]; f is clamped to
 * [0, min(g1, 0.999)], f <= 0 returns the medium unchanged). Absorption σ(1 − ω) and the transport
 * extinction σ(1 − ωg1) are kept. */
void cu_light_delta_m(double f, double sigma, double omega, double g1, double *sigma_s, double *omega_s, double *g_s);

/* Upstream mode's interpolation of τ in the previous slice: clamped Catmull-Rom (less sideways
 * blur of shadow edges, the default) or the paper's bilinear. docs/light.md has both errors. */
typedef enum cu_upstream_interp { CU_UPSTREAM_CUBIC = 0, CU_UPSTREAM_BILINEAR = 1 } cu_upstream_interp;

#define CU_LIGHT_MS_LOBES 16

typedef struct cu_light_field {
    int nx, ny, nz;
    float *direct;        /* owned */
    float *ms;            /* owned */
    /* Added by cloud_light, optional and beyond the paper's isotropic ms (docs/contract.md §3.8): the angular
     * shape of the multiply scattered light, a mixture of Henyey–Greenstein lobes about −L, one per
     * order n = 2..M with g_n = <μ>^n (<μ> the phase function's mean cosine) and weight = that
     * order's share of the pattern's energy. A ray caster that wants it multiplies ms by
     * cu_light_ms_phase(field, μ) (4π-average 1, so energy is unchanged). 0 lobes: isotropic. */
    int ms_lobes;
    double ms_lobe_g[CU_LIGHT_MS_LOBES], ms_lobe_w[CU_LIGHT_MS_LOBES];
    /* Isotropic in-scattered ambient radiance per unit I0 (owned), NULL without ambient light. */
    float *ambient;
    /* cu_light_params.ambient_split (owned, else NULL): the isotropic in-scattered radiance of a sky
     * of unit radiance alone and of a ground of unit radiance alone (all orders the sun's light has). */
    float *ambient_sky_unit, *ambient_ground_unit;
    /* First-order angular term of ms (cu_light_params.ms_flux; owned, NULL without): 3 arrays of
     * nx·ny·nz floats (x, y, z components, one after another), so that the in-scattered radiance
     * toward an observer in direction ω_o (unit, from the point toward the observer) is
     * ms + ms_dir·ω_o. From the P1 radiance L(ω) = (φ + 3F·ω)/(4π) of the photons' fluence φ and
     * net flux F, convolved with the phase function: ms_dir = 3<μ>F/(4π), <μ> its mean cosine,
     * with F clamped to 3|F| <= φ (L >= 0 in every direction), so ms + ms_dir·ω_o >= (1 − <μ>)·ms. */
    float *ms_dir;
    /* delta-M (cu_light_params.ms_peak; owned, NULL without): per cell the sunlight that scattered
     * only into the phase function's forward peak, E = exp(−(1 − ω·f)·τ) − exp(−τ) (`direct` stays
     * exp(−τ)), in-scattered toward ω_o as E·p_HG(ms_peak_g, μ)/(4π), μ = (−L)·ω_o, with
     * ms_peak_g = <μ>·c: the peak light is spread about −L with mean cosine c (docs/light.md §10). */
    float *ms_peak;
    double ms_peak_g;
    /* Per-view tallies (cu_light_params.ms_views; owned, NULL without): ms_view_count arrays of the
     * multiple-scattering grid's cells (ms_view_nx·ny·nz, cells of ms_view_f³ voxels), the
     * in-scattered radiance of orders 2..M toward ms_view_dir[k]; cu_light_view_ms puts view k
     * on the voxels (in place of ms + ms_dir·ω_o for that view). */
    float *ms_view;
    cu_v3 *ms_view_dir;
    int ms_view_count, ms_view_nx, ms_view_ny, ms_view_nz, ms_view_f;
    /* What the ambient parts were computed from (grid size, medium, phase, photons, radiances;
     * all 0: nothing yet), compared by cu_light_params.ambient_from. */
    double ambient_in[16];
} cu_light_field;

typedef struct cu_light_timings {
    double pattern, absorption, scattering; /* seconds */
} cu_light_timings;

cu_status cu_light_compute(const cu_grid *g, const cu_light_params *p, cu_light_field *out,
                           cu_light_timings *timings, cu_error *err);
void cu_light_field_free(cu_light_field *f);
/* Free everything but the ambient parts and what they were computed from (ambient_in, the size):
 * what a later cu_light_params.ambient_from on the same grid reads. */
void cu_light_field_keep_ambient(cu_light_field *f);
/* Σ_k w_k·p_HG(g_k, μ) over the field's ms lobes (1 when it has none), μ the cosine between −L and
 * the direction toward the observer, as for single scattering. Optional: see cu_light_field. */
double cu_light_ms_phase(const cu_light_field *f, double mu);
/* The index of the per-view tally whose direction is within 1.5° of o (unit), or −1. */
int cu_light_view_find(const cu_light_field *f, cu_v3 o);
/* View k's tally interpolated to every voxel centre (trilinear, as ms is): dst has nx·ny·nz floats. */
void cu_light_view_ms(const cu_light_field *f, int k, float *dst);
/* The same on `threads` threads (<= 0: all cores): the same bytes. */
void cu_light_view_ms_threads(const cu_light_field *f, int k, float *dst, int threads);

#endif
