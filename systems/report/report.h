/* report.h — error against run time (docs/accuracy.md): image metrics, the sweeps of `cumulus report`,
 * and their CSV / SVG / HTML writers.
 *
 * Metrics (cu_report_compare) compare a test image (premultiplied linear RGBA, cu_image) with a
 * reference given as premultiplied radiance (RGB), alpha and, optionally, the reference's own
 * per-pixel standard error (the path tracer's noise, so it can be taken out of squared errors):
 *   rmse_rad    sqrt(mean over pixels and channels (o − r)²)                   (per unit I0)
 *   rmse_rad_nc sqrt(max(0, mse − mean se²)): the same with the reference noise removed
 *   rel_rmse    rmse_rad_nc / mean radiance of the reference's cloud pixels (alpha >= 0.01)
 *   rmse_alpha  sqrt(mean (αo − αr)²)
 *   rel_mean    (mean o − mean r) / mean r over all pixels (signed)
 *   ssim        mean SSIM (Wang et al. 2004) of luminance over 8×8 windows, stride 4, constants
 *               C1 = (0.01·Lmax)², C2 = (0.03·Lmax)² with Lmax the larger image maximum. SSIM is
 *               used because the billboard's errors are structural (ghosted, doubled or shifted
 *               edges between blended views) and RMSE averages them away; luminance because the
 *               clouds are grey. It has a noise floor against the path tracer (noise is
 *               "structure"), so the report also gives it against the noise-free volume render.
 * The sweep runner (cu_report_run) and its layout are described in docs/accuracy.md.
 *
 * Ownership: cu_report_run writes files only; cu_report_plot_* take borrowed arrays.
 */
#ifndef CU_REPORT_H
#define CU_REPORT_H

#include <stdbool.h>
#include <stdio.h>

#include "core/image.h"
#include "core/log.h"
#include "scene/scene.h"

typedef struct cu_report_metrics {
    double rmse_rad, rmse_rad_nc, rel_rmse, rmse_alpha, rel_mean, ssim;
    double mean_test, mean_ref; /* mean radiance (luminance-free grey: channel mean) over all pixels */
    bool finite;                /* every value of the test image was finite */
} cu_report_metrics;

/* ref_rad: w*h*3, ref_alpha: w*h, ref_se: w*h*3 or NULL. The test image must be w×h. */
void cu_report_compare(const cu_image *test, const float *ref_rad, const float *ref_alpha, const float *ref_se,
                       cu_report_metrics *m);
/* SSIM of two w×h luminance images (values >= 0); 1 when identical. */
double cu_report_ssim(const float *a, const float *b, int w, int h);

/* Pareto front of (x, y) points, minimising both: on[i] = true for a point that no other point
 * beats in both coordinates (ties: the first one stays). Returns the number on the front. */
int cu_report_pareto(const double *x, const double *y, int n, bool *on);

/* One series of a plot: n points, a name, optional per-point labels. */
typedef struct cu_report_series {
    const char *name;
    const double *x, *y;
    const char *const *labels; /* may be NULL */
    int n;
} cu_report_series;

/* A log–log SVG scatter plot; the Pareto front over all series' points is drawn as a line and
 * its points ringed. Non-positive or non-finite values are clamped to the axis floor and drawn
 * hollow. */
cu_status cu_report_plot_svg(const char *path, const char *title, const char *xlabel, const char *ylabel,
                             const cu_report_series *series, int nseries, cu_error *err);

/* CSV check (used by the tests and by --quick's self-check): every row has the header's field
 * count, at least `min_rows` rows, and every field of the named numeric columns parses as a finite
 * number. Returns 0 or CU_EXIT_CHECK with err naming file:line. */
cu_status cu_report_csv_check(const char *path, int min_rows, const char *const *numeric_cols, int ncols,
                              cu_error *err);

typedef struct cu_report_desc {
    const cu_scene *scene;
    int cloud;              /* which cloud of the scene is measured (alone) */
    const char *out_dir;
    bool quick;             /* few points, small images (ctest) */
    int threads;            /* <= 0: all cores */
    int resolution;         /* image side; 0 = 24 (quick) / 64 */
    int ref_spp;            /* reference samples per pixel; 0 = 32 (quick) / 256 */
    int ref_voxels;         /* the reference's grid; 0 = 50 (quick) / 100 */
    bool progress;          /* progress bar on stderr */
    unsigned long long seed;
    bool generic_loop;      /* the ray caster's generic inner loop (cloud_bake/raycast.h) */
} cu_report_desc;

/* Runs every sweep, writes DIR/<sweep>.csv, DIR/<sweep>.svg, DIR/pareto.svg, DIR/index.html and
 * DIR/summary.txt. Returns 0, CU_EXIT_INPUT (bad desc or scene) or CU_EXIT_IO. */
cu_status cu_report_run(const cu_report_desc *d, cu_error *err);

/* The sweeps it writes (NULL-terminated), for checks. */
extern const char *const cu_report_sweeps[];

/* ---- the light-model sweep (report_light.c, docs/accuracy.md "Light models") -------------------
 * Each light model against the path tracer from eight directions around the sun (cu_report_light_views:
 * the angle between the line of sight and the direction to the sun, and from below), on the
 * scene's cloud, the single cloud and it three times thicker, each with Cornette–Shanks 0.85,
 * Henyey–Greenstein 0.85 and isotropic scattering. Writes DIR/light_sweep.csv, .json, .md, .svg. */
#define CU_REPORT_LIGHT_VIEWS 8
#define CU_REPORT_LIGHT_MAX_MODELS 16
extern const char *const cu_report_light_views[CU_REPORT_LIGHT_VIEWS];

typedef struct cu_report_light_desc {
    const cu_cloud_desc *scene_cloud;  /* the scene's cloud of the default cases ("<name>-PHASE"; "<name>5-PHASE": at β = 5/m) */
    const cu_cloud_desc *scene_clouds; /* the scene's clouds: any of them may be named in cases (may be NULL) */
    int scene_cloud_count;
    const cu_cloud_desc *single_cloud; /* the single cloud (cases "single-PHASE", "thick-PHASE": 3× its β, "big-PHASE": 3× its size) */
    const cu_sun *sun;                 /* its direction (irradiance 1 and no ambient light are used) */
    const char *out_dir;
    bool quick;                        /* cases single-iso, single-hg, <name>-cs; models paper, flux, views; 64x48 px, 32 spp */
    const char *models;                /* comma list (paper, flux, deltam, views, truncN); NULL: the mode's */
    const char *cases;                 /* comma list of CLOUD-PHASE (PHASE cs, hg, iso); NULL: the mode's (12 in full) */
    const char *views;                 /* comma list of cu_report_light_views; NULL: all eight */
    int width;                         /* image width (height 3/4 of it); 0: 48 quick, 96 full */
    int ref_spp;                       /* 0: 32 quick, 64 full */
    int ref_voxels;                    /* the reference's grid; 0: 100 (the bake's) */
    int bake_resolution;               /* the ring view timed for bake_s; 0: 64 quick, 256 full */
    int threads;                       /* <= 0: all cores */
    bool progress;                     /* a line per case and model on stderr */
    unsigned long long seed;           /* the path tracer's; 0 = 1 */
    bool generic_loop;
    const char *ref_cache;             /* NULL, or a folder of reference images kept between runs (--ref-cache) */
} cu_report_light_desc;

typedef struct cu_report_light_row {
    char cloud[CU_NAME_MAX + 2], phase[4], view[8], model[16];
    double ref_mean, bake_mean, ratio, abslog, block_rmse, ref_noise, net_rmse;
    bool met;                          /* abslog <= 0.08 and net_rmse <= 0.15 */
    int pixels, blocks;
    double light_s, ring_view_s, bake_s, view_s; /* wall seconds */
} cu_report_light_row;

typedef struct cu_report_light_result {
    cu_report_light_row *rows;         /* case by case, model by model, view by view */
    int nrows, nmodels;
    char models[CU_REPORT_LIGHT_MAX_MODELS][16];
    int met[CU_REPORT_LIGHT_MAX_MODELS];    /* views within both targets, per model */
    bool front[CU_REPORT_LIGHT_MAX_MODELS]; /* on the Pareto front of mean |log| against mean bake_s */
} cu_report_light_result;

/* Runs the sweep and writes its files. Returns 0, CU_EXIT_INPUT (bad list: err names the flag,
 * --models, --cases, --views or --resolution) or CU_EXIT_IO. */
cu_status cu_report_light_run(const cu_report_light_desc *d, cu_report_light_result *res, cu_error *err);
void cu_report_light_result_free(cu_report_light_result *res);

#endif
