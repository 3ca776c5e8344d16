/* reference.h — the reference renderer: an unbiased Monte Carlo volumetric path tracer (docs/contract.md §3.7,
 * docs/reference.md). Every error figure of the project is measured against it.
 *
 * What it computes: the radiance of the clouds alone (premultiplied, background 0) lit by a
 * directional sun of irradiance I0 from direction L (toward the sun), over the same voxel density
 * grids the bake uses (trilinear between voxel centres, σt = β·ρ, σs = ω·σt), with every order of
 * scattering (or at most `max_order`), the exact phase function of each cloud (Cornette–Shanks,
 * Henyey–Greenstein or isotropic, p/(4π) a density over solid angle), and alpha = 1 − T along the
 * primary ray.
 *
 * How: free flights by delta tracking against a majorant grid (per-block maxima of the density,
 * walked with a 3-D DDA so empty blocks cost one step); next-event estimation toward the sun at
 * every real collision with ratio-tracking transmittance; new directions sampled exactly from the
 * phase function; Russian roulette on the path weight. All of it is unbiased. Several clouds are
 * one medium: each cloud keeps its own tentative-collision stream and the nearest one wins
 * (superposition of Poisson processes), and transmittance is the product over clouds.
 *
 * World space (docs/contract.md §1, §2): a cloud's object frame has its centre at `position` and is rotated
 * about +y by `yaw` degrees: world = position + R_y(yaw)·object with the right-handed
 * R_y(θ) = [[cosθ, 0, sinθ], [0, 1, 0], [−sinθ, 0, cosθ]]; the grid's min corner sits at
 * grid->origin in object space.
 *
 * Determinism: sample s of pixel p draws from a PCG32 stream seeded with hash(seed, p, s), and
 * every pixel sums its samples in index order, so the image is byte-identical for any thread
 * count and any split into progressive passes.
 *
 * Ownership: cu_ref_scene_make allocates the scene (cu_ref_scene_destroy), which borrows the grids;
 * cu_ref_render fills a cu_ref_image (cu_ref_image_free).
 */
#ifndef CU_REFERENCE_H
#define CU_REFERENCE_H

#include <stdbool.h>
#include <stdint.h>

#include "cloud_model/cloud_model.h"
#include "core/cmath.h"
#include "core/log.h"
#include "core/rng.h"
#include "scene/scene.h"

/* One cloud instance. Zero means default where a default exists. */
typedef struct cu_ref_cloud_desc {
    const cu_grid *grid;   /* borrowed; must outlive the scene */
    double position[3];    /* world position of the object origin (the cloud centre) */
    double yaw;            /* degrees about +y */
    double extinction;     /* β in 1/m (> 0; 0 = 0.01) */
    double albedo;         /* ω in [0, 1] (the default 1 cannot be told from 0: pass it) */
    cu_phase_desc phase;   /* the table is ignored: the reference always evaluates exactly */
} cu_ref_cloud_desc;

/* How a path treats the sun's forward lobe (reference.c, trace): all are unbiased; they differ in
 * noise per second on peaked phase functions. DEFAULT is the best measured (docs/reference.md). */
typedef enum cu_ref_estimator {
    CU_REF_ESTIMATOR_DEFAULT = 0,
    CU_REF_ESTIMATOR_NEE = 1,        /* plain next-event estimation */
    CU_REF_ESTIMATOR_MIS = 2,        /* + one extra sun-lobe direction per vertex, balance heuristic */
    CU_REF_ESTIMATOR_GUIDED = 3,     /* continuation drawn from a phase/sun-lobe mixture */
    CU_REF_ESTIMATOR_GUIDED_MIS = 4, /* both */
} cu_ref_estimator;
#define CU_REF_ESTIMATOR_BEST CU_REF_ESTIMATOR_MIS

typedef struct cu_ref_desc {
    const cu_ref_cloud_desc *clouds;
    int cloud_count;
    double sun_dir[3];     /* toward the sun (normalised here); y <= 0: no direct light */
    double irradiance[3];  /* I0 RGB */
    int max_order;         /* at most this many scattering events; 0 = all orders */
    int block;             /* majorant block side in voxels; 0 = 8 (docs/reference.md) */
    int estimator;         /* cu_ref_estimator */
    double guide;          /* guided estimators: fraction of sun-lobe continuations; 0 = 0.25 */
    /* Beyond the paper (docs/contract.md §3.8): uniform ambient radiance per unit I0 of the sky (directions with y > 0) and the
     * ground (y <= 0) seen by a path that escapes after at least one scattering (scene sun.ambient;
     * 0 = none). The camera ray itself never picks it up: images show the clouds alone. */
    double ambient_sky, ambient_ground;
} cu_ref_desc;

typedef struct cu_ref_scene cu_ref_scene;

/* Validates the clouds (exit 2 naming the field) and builds the majorant grids. */
cu_status cu_ref_scene_make(cu_ref_scene **out, const cu_ref_desc *d, cu_error *err);
void cu_ref_scene_destroy(cu_ref_scene *s);

/* One path sample along the ray (origin, unit dir): *radiance is the scattered radiance per unit
 * irradiance (multiply by I0), *transmittance an unbiased ratio-tracking estimate of T(∞) along
 * the ray (either pointer may be NULL to skip that work). */
void cu_ref_trace(const cu_ref_scene *s, cu_v3 origin, cu_v3 dir, cu_rng *rng, double *radiance,
                  double *transmittance);
/* Unbiased estimate of the transmittance from `origin` along `dir` to infinity (ratio tracking). */
double cu_ref_transmittance(const cu_ref_scene *s, cu_v3 origin, cu_v3 dir, cu_rng *rng);
/* Extinction σt (1/m) at a world point: the sum over clouds. For tests and quadratures. */
double cu_ref_extinction(const cu_ref_scene *s, cu_v3 p);
/* The scene's resolved sun: unit direction toward the sun and whether it lights the clouds. */
cu_v3 cu_ref_sun(const cu_ref_scene *s, bool *visible);

typedef enum cu_ref_target {
    CU_REF_TARGET_MEAN = 0, /* rel_mean: the relative standard error of the image's mean radiance */
    CU_REF_TARGET_RMS = 1,  /* rel_rms: per-pixel standard error (RMS) over the mean cloud radiance */
} cu_ref_target;

typedef struct cu_ref_render_desc {
    double eye[3], look[3];
    double fov;            /* vertical degrees */
    int width, height;
    int spp;               /* samples per pixel; with target_error: the most it may take */
    double target_error;   /* > 0: progressive passes until the target metric <= target_error */
    int target_metric;     /* cu_ref_target: which error target_error bounds (default rel_mean) */
    int min_spp;           /* passes never stop before this many (0 = 16) */
    uint64_t seed;
    int threads;           /* <= 0: all cores */
    bool quiet;            /* no progress log */
} cu_ref_render_desc;

/* Result. Error measures (se_p: standard error of pixel p's mean, from its sample variance):
 *   rel_mean = sqrt(Σ_p se_p²) / Σ_p L_p over all pixels: the relative standard error of the
 *              image's mean radiance (what --target-error bounds by default);
 *   rel_rms  = sqrt(mean_C se_p²) / mean_C L_p over the cloud pixels C = {alpha >= 0.01}: the
 *              per-pixel noise level relative to the mean cloud radiance;
 *   rel_median = the median over C of se_p / L_p (per-pixel relative error of a typical pixel).
 * Radiance figures use the luminance-free scalar estimate (the path tracer is grey: RGB = I0·L). */
typedef struct cu_ref_image {
    int width, height;
    float *radiance;       /* w*h*3, premultiplied linear, clouds alone; row 0 on top; owned */
    float *alpha;          /* w*h */
    float *stderr_rgb;     /* w*h*3: standard error of each radiance value */
    float *alpha_stderr;   /* w*h */
    int spp;               /* samples per pixel taken */
    int passes;
    long long samples;     /* paths traced */
    double seconds, samples_per_second;
    double rel_rms, rel_mean, rel_median, mean_radiance; /* see above; mean_radiance over C, per unit I0 */
    int cloud_pixels;
} cu_ref_image;

cu_status cu_ref_render(const cu_ref_scene *s, const cu_ref_render_desc *d, cu_ref_image *out, cu_error *err);
void cu_ref_image_free(cu_ref_image *img);

/* ---- Homogeneous slab (validation against van de Hulst's tables) ----
 * A plane-parallel slab of optical thickness τ, index-matched, lit at normal incidence; photons
 * are traced forward (analog free paths, implicit absorption by weight, Russian roulette).
 * R and T are fractions of the incident energy; T includes the unscattered part exp(−τ). */
typedef struct cu_slab_desc {
    double tau;            /* > 0 */
    double albedo;         /* [0, 1] */
    cu_phase_desc phase;
    long long samples;     /* photons; 0 = 1,000,000 */
    uint64_t seed;
    int threads;
} cu_slab_desc;

typedef struct cu_slab_result {
    double R, T, A;        /* reflected, transmitted (incl. direct), absorbed */
    double R_se, T_se, A_se; /* standard errors */
    double T_direct;       /* exp(−τ), exact */
    long long samples;
    double seconds;
} cu_slab_result;

cu_status cu_slab_run(const cu_slab_desc *d, cu_slab_result *r, cu_error *err);

/* Rotation about y by yaw toward increasing φ = atan2(z, x) (object +x goes to world +z at yaw
 * 90°), the project-wide convention shared with the bake (cu_yaw_to_world in cloud_bake/raycast.h):
 * object -> world direction, and its inverse. c = cos(yaw), s = sin(yaw). */
static inline cu_v3 cu_ref_yaw_apply(cu_v3 v, double c, double s) {
    return cu_v3_make(c * v.x - s * v.z, v.y, s * v.x + c * v.z);
}
static inline cu_v3 cu_ref_yaw_invert(cu_v3 v, double c, double s) {
    return cu_v3_make(c * v.x + s * v.z, v.y, -s * v.x + c * v.z);
}

#endif
