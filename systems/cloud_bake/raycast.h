/* raycast.h — projection of a lit voxel cloud onto an image (paper §5.3, docs/contract.md §3.6).
 *
 * The paper's third rendering step: for every pixel of the projection plane a ray is sent from
 * the observer through the cloud volume and the light along it is accumulated,
 *   L = ∫ T(s)·σs(s)·[ I0·direct(s)·p(μ)/(4π) + I0·ms(s) ] ds ,  T(s) = exp(−∫0^s σt) ,
 *   alpha = 1 − T(∞),
 * with σt = β·ρ, σs = ω·σt, `direct` = exp(−τ) and `ms` = J_ms/I0 from the light field
 * (cloud_light/light.h). Single scattering is evaluated exactly per ray with the view-dependent
 * phase: μ, the cosine between the light's propagation direction −L and the direction toward
 * the observer −d, is L·d and is the same for every sample of one ray. Orders 2..M are
 * isotropic (ms).
 *
 * Sampling: density, direct and ms are interpolated trilinearly between voxel centres; a ray is
 * clipped to the grid box and cut into equal steps of about `step` voxels (default 0.5), each
 * integrated exactly for a constant medium (T·ω·J·(1 − e^{−σt·ds})), so any optical depth gives a
 * finite result and energy is never created. Empty space is skipped with a coarse brick grid
 * (16³ cells, each flagged occupied when any cell of the brick plus a one-cell apron has density,
 * so a skipped sample is exactly zero), and inside an occupied brick a per-cell flag (any of the
 * 8 trilinear corners non-zero) skips the fetch of a zero sample. The march stops when
 * T < t_min (default 1e-4); alpha then misses at most t_min: `exact_alpha` keeps marching
 * density alone past that point so alpha (and τ) stay exact to the quadrature error.
 * The inner loop (raycast_march.inc) exists twice, generic and AVX2+FMA, picked once per volume
 * (cu_volume_desc.generic_loop forces the generic one); they agree to rounding, not bit for bit.
 *
 * Everything here is in the cloud's object space (grid frame, metres). Radiance is grey per unit
 * I0; images multiply by the RGB irradiance, giving premultiplied linear RGB + alpha. Results
 * depend on the pixel only, never on the thread that computed it.
 */
#ifndef CU_RAYCAST_H
#define CU_RAYCAST_H

#include <stdbool.h>
#include <stdint.h>

#include "cloud_light/light.h"
#include "cloud_light/phase.h"
#include "cloud_model/cloud_model.h"
#include "core/cmath.h"
#include "core/image.h"
#include "core/log.h"

#ifndef CU_VOLUME_BRICK
#define CU_VOLUME_BRICK 16 /* cells per brick side (empty-space skipping; 16 beat 4, 8, 12 in A/B runs) */
#endif

/* What the ray caster samples; zero means default where a default is named. */
typedef struct cu_volume_desc {
    const cu_grid *grid;          /* density (required; copied, the caller may free it after) */
    const cu_light_field *light;  /* NULL: unlit (radiance 0, alpha only); copied */
    double extinction;            /* β, 1/m */
    double albedo;                /* ω */
    const cu_phase *phase;        /* NULL: isotropic; must outlive the volume */
    cu_v3 sun_dir;                /* object space, toward the sun (normalised here) */
    double step;                  /* sample spacing in voxels; 0 = 0.5 */
    double t_min;                 /* early termination threshold; 0 = 1e-4, < 0 = never */
    bool exact_alpha;             /* keep integrating σt after termination (alpha exact) */
    int threads;                  /* preparing the volume; <= 0: all cores */
    /* Beyond the paper, docs/contract.md §3.8 (opt-in, bake.ms_phase "lobes"): weight ω·ms by the light field's angular
     * shape cu_light_ms_phase(light, μ) instead of treating it as isotropic. false: the paper's. */
    bool ms_lobes;
    /* The generic inner loop even where the CPU has AVX2 + FMA (false: the fastest the CPU runs;
     * `cumulus` sets it for CUMULUS_NO_SIMD=1, to compare the two). */
    bool generic_loop;
} cu_volume_desc;

/* A prepared volume: padded, interleaved (ρ, direct, ω·ms, ω·ambient or 0) cells and the brick grid.
 * Ambient light shares ms's channel unless ms has an angular shape (then the fourth). */
/* β·ρ·h of one voxel above which a volume is optically thick (cu_volume.thick). */
#define CU_VOLUME_THICK_TAU CU_LIGHT_THICK_TAU

typedef struct cu_volume {
    int nx, ny, nz;               /* cells of the source grid */
    int px, py, pz;               /* padded: n + 2 (a ring of zero cells, no bounds checks) */
    double voxel;                 /* metres */
    double origin[3];             /* object-space min corner of the source grid */
    float *cells;                 /* px*py*pz*4 floats; owned */
    int bx, by, bz;               /* bricks over the padded cells */
    uint8_t *brick_occupied;      /* bx*by*bz; owned */
    uint8_t *cell_occupied;       /* px*py*pz: any of the 8 corners x..x+1, y..y+1, z..z+1 has density */
    float beta, omega;
    float step;                   /* voxels */
    float t_min;
    bool exact_alpha;
    bool lit;
    const cu_phase *phase;
    cu_v3 sun_dir;
    bool simd;                    /* the AVX2 + FMA inner loop (raycast_march.inc) */
    /* Optically thick (docs/light.md §10 "Optically thick clouds"): some voxel has β·ρ·h above
     * CU_VOLUME_THICK_TAU. Lit rays then take the skin march of raycast.c (sub-steps where one step
     * is optically thick, the sun's optical depth marched from each sample, ms carried to the skin);
     * never set for a thinner volume, whose bytes do not change. */
    bool thick;
    bool thick_sun;               /* the light field has direct light somewhere (else the skin march has none either) */
    /* The angular shape of ms (cu_volume_desc.ms_lobes): only the lobe fields are used; ms_lobes
     * = 0 is the paper's isotropic ms. */
    cu_light_field ms_shape;
    bool has_ambient;             /* the light field has ambient light (cu_light_params.ambient_*) */
    /* The light field when it has the flux term ms_dir (borrowed): cu_volume_render* then repacks
     * the ms channel for the camera's direction from the cloud (ms + ms_dir·ω_o) into a copy of the
     * cells for that image; cu_volume_trace and the transmittance map use ms alone. */
    const cu_light_field *dir_light;
    /* The light field when its ambient light is split by source (ambient_sky_unit and
     * ambient_ground_unit; borrowed): cu_volume_render* then casts the image three times — the sun's
     * light (these cells, which hold no ambient light), a sky of unit radiance alone and a ground of
     * unit radiance alone — into R, G and B (docs/time_of_day.md §7); alpha is the same in all three.
     * The render's irradiance is not applied then: each channel is per unit light. */
    const cu_light_field *split_light;
} cu_volume;

/* Build the padded sample volume and its brick grid. Returns CU_EXIT_INPUT for a missing or
 * mismatched grid/light field, CU_EXIT_IO when out of memory. Release with cu_volume_fini. */
cu_status cu_volume_init(cu_volume *v, const cu_volume_desc *d, cu_error *err);
/* With the flux term (dir_light): set the ms channel of v's own cells for an eye at `eye` (object
 * space; `fwd` is used when the eye is at the centre), so cu_volume_trace sees it too. For a
 * renderer that traces single rays from one eye (`cumulus render --mode volume`); not thread-safe
 * with renders of v in flight. Without the flux term it does nothing. */
void cu_volume_aim(cu_volume *v, cu_v3 eye, cu_v3 fwd, int threads);
void cu_volume_fini(cu_volume *v);

/* What one ray gathered: grey radiance per unit I0 (premultiplied), alpha = 1 − T, the optical
 * depth along the part that was integrated, the sample count (for benchmarks). */
typedef struct cu_ray_result {
    float radiance;
    float alpha;
    float tau;
    int samples;
} cu_ray_result;

/* Integrate the ray o + t·d (object space, d unit, t >= 0) through the volume. */
void cu_volume_trace(const cu_volume *v, cu_v3 o, cu_v3 d, cu_ray_result *r);
/* Optical depth ∫σt along the whole line through p with direction d (both ways, no early
 * termination): the sun transmittance map stores exp(−this). */
double cu_volume_line_depth(const cu_volume *v, cu_v3 p, cu_v3 d);

/* Render a perspective camera given in object space: premultiplied linear RGB = I0·L, alpha (the bake
 * passes I0 = 1, 1, 1: cu_cloud_volume.irradiance).
 * `img` is allocated to the camera's size (free with cu_image_free). `samples` (may be NULL)
 * receives the number of samples taken. */
cu_status cu_volume_render(const cu_volume *v, const cu_camera *cam, const double irradiance[3], int threads,
                           cu_image *img, uint64_t *samples, cu_error *err);

/* The same camera seen at 1/k of its resolution (reduced views): output pixel (x, y) is
 * the mean of the k×k rays through the camera's pixels (k·x + i, k·y + j), so the image equals
 * the camera's full-resolution image box-filtered by k — level log2 k of its mip chain for a
 * power of two k — up to float rounding; it casts as many rays as the full image. The camera's
 * width and height must be multiples of k (else CU_EXIT_INPUT); k = 1 is cu_volume_render. */
cu_status cu_volume_render_supersampled(const cu_volume *v, const cu_camera *cam, const double irradiance[3], int k,
                                        int threads, cu_image *img, uint64_t *samples, cu_error *err);

/* An orthographic map along `dir` (unit, object space) over a square of side `size` centred on
 * `center`, with image axes `right` and `up` (unit, perpendicular to dir): each texel stores
 * exp(−τ) of the whole line through it in RGB, alpha 1. */
cu_status cu_volume_render_transmittance(const cu_volume *v, cu_v3 center, cu_v3 right, cu_v3 up, cu_v3 dir,
                                         double size, int resolution, int threads, cu_image *img, cu_error *err);

/* Yaw (degrees about +y) between world and object space (the cloud's `yaw`): object +x points
 * at world φ = yaw, i.e. world = (x·cos − z·sin, y, x·sin + z·cos). */
cu_v3 cu_yaw_to_world(cu_v3 obj, double yaw_deg);
cu_v3 cu_yaw_to_object(cu_v3 world, double yaw_deg);

#endif
