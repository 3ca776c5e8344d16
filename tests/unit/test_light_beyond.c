/* test_light_beyond.c — the light options beyond the paper, docs/contract.md §3.8 (docs/light.md §8), through the CLI:
 * `cumulus render --mode volume` (the bake's own ray caster and light field) against
 * `--mode reference` (the path tracer), both writing --float PFMs of the cloud alone.
 *   - ambient light (sun.ambient): with the sun below the horizon the only light is the sky and
 *     ground radiance; in a thin cloud its single scattering (reference --max-order 1) is what the
 *     bake's 6-direction quadrature computes, so the two agree closely;
 *   - the coarse multiple-scattering grid (bake.ms_voxels) brings the thick default-scene cloud's
 *     side views much closer to the all-orders reference than the fine grid with the same options;
 *   - the options default to off: a scene without them bakes the paper's model, byte for byte the
 *     same as one that spells out their zero values. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/image.h"
#include "core/util.h"
#include "tests/test.h"

/* photons_are_closer…: measured 0.40 (pattern 0.81); 0.46 is a factor of 1.58 */
#define PHOTON_BOUND 0.46
/* flux_term_is_closer…: measured 0.21 (isotropic photons 0.40); 0.26 is a factor of 1.30 */
#define FLUX_BOUND 0.26
/* view_tallies_and_delta_m…: measured 0.088 (delta-M 0.073, flux 0.209); 0.12 is a factor of 1.36 */
#define VIEWS_BOUND 0.12

static void write_text(const char *path, const char *text) {
    FILE *f = fopen(path, "wb");
    CHECK(f != NULL);
    if (!f) return;
    fputs(text, f);
    fclose(f);
}

/* Mean radiance per covered pixel, Σ L / Σ alpha, of PREFIX.pfm / PREFIX_alpha.pfm. */
static double radiance_per_alpha(const char *prefix) { /* prefix shorter than 1024 */
    char p[1100];
    int w, h, c, wa, ha, ca;
    float *rad = NULL, *alpha = NULL;
    snprintf(p, sizeof p, "%s.pfm", prefix);
    if (cu_pfm_read(p, &w, &h, &c, &rad, NULL)) return -1;
    snprintf(p, sizeof p, "%s_alpha.pfm", prefix);
    if (cu_pfm_read(p, &wa, &ha, &ca, &alpha, NULL) || wa != w || ha != h) {
        free(rad);
        free(alpha);
        return -1;
    }
    double sl = 0, sa = 0;
    for (int i = 0; i < w * h; i++) {
        sl += rad[(size_t)i * (size_t)c];
        sa += alpha[i];
    }
    free(rad);
    free(alpha);
    return sa > 0 ? sl / sa : -1;
}

static double render(const char *scene, const char *mode, const char *eye, const char *look, const char *extra,
                     const char *tag) {
    char prefix[1024], cmd[4096];
    snprintf(prefix, sizeof prefix, "%s/%s", cu_test_tmpdir(), tag);
    snprintf(cmd, sizeof cmd,
             "render %s --mode %s --eye %s --look %s --fov 24 --size 64x64 %s --out %s.png --float %s", scene, mode,
             eye, look, extra, prefix, prefix);
    char *err = NULL;
    int rc = cu_test_run_cumulus(cmd, NULL, &err);
    CHECK_MSG(rc == 0, "cumulus %s -> %d: %s", cmd, rc, err ? err : "");
    free(err);
    return rc == 0 ? radiance_per_alpha(prefix) : -1;
}

/* A thin cloud (optical depth about 0.4 through the centre) under a sun below the horizon. */
static const char *THIN =
    "{\"version\": 1, \"sun\": {\"direction\": [0.3, -0.5, 0.2], \"ambient\": [0.05, 0.02]},\n"
    " \"shadows\": \"off\", \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60},\n"
    " \"bake\": {\"views\": 4, \"resolution\": 32, \"voxels\": 40, \"orders\": 1, \"ray_step\": 0.5,\n"
    "          \"phase\": {\"model\": \"isotropic\"}},\n"
    " \"clouds\": [{\"name\": \"thin\", \"position\": [0, 1500, 0], \"extinction\": 0.0005,\n"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, "
    "\"density_surface\": 0.2}]}]}\n";

TEST(light_beyond, ambient_single_scattering_matches_the_reference) {
    char scene[1024];
    snprintf(scene, sizeof scene, "%s/thin.json", cu_test_tmpdir());
    write_text(scene, THIN);
    /* from the side and from straight below (where the ground-facing half would show a wrong split) */
    const char *eyes[2] = {"-2500,1500,0", "0,0,0.1"};
    for (int k = 0; k < 2; k++) {
        char t1[32], t2[32];
        snprintf(t1, sizeof t1, "thin_vol_%d", k);
        snprintf(t2, sizeof t2, "thin_ref_%d", k);
        double v = render(scene, "volume", eyes[k], "0,1500,0", "", t1);
        double r = render(scene, "reference", eyes[k], "0,1500,0", "--spp 256 --max-order 1 --seed 3", t2);
        printf("light_beyond: ambient, thin cloud, eye %s: volume %.6f, reference %.6f (%+.1f%%)\n", eyes[k], v, r,
               100.0 * (v / r - 1));
        CHECK(v > 0 && r > 0);
        /* measured within 2 % here; the bound leaves room for the reference's noise */
        CHECK_MSG(fabs(v / r - 1) < 0.05, "eye %s: volume %g vs reference %g", eyes[k], v, r);
    }
}

/* One ellipsoid of the default scene's thickness (optical diameter about 20), the sun and ambient
 * light of the default scene, seen from three sides. */
static void thick_scene_beta(char *path, size_t cap, const char *name, const char *bake_extra, double beta) {
    char text[4096];
    snprintf(text, sizeof text,
             "{\"version\": 1, \"sun\": {\"direction\": [-0.8925, 0.4226, -0.1574], \"ambient\": [0.04, 0.02]},\n"
             " \"shadows\": \"off\", \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60},\n"
             " \"bake\": {\"views\": 4, \"resolution\": 32, \"voxels\": 64, \"ray_step\": 1 %s},\n"
             " \"clouds\": [{\"name\": \"thick\", \"position\": [0, 1600, 0], \"extinction\": %g,\n"
             "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [500, 300, 420], \"density_center\": 0.9, "
             "\"density_surface\": 0.2}]}]}\n",
             bake_extra, beta);
    snprintf(path, cap, "%s/%s.json", cu_test_tmpdir(), name);
    write_text(path, text);
}
static void thick_scene(char *path, size_t cap, const char *name, const char *bake_extra) {
    thick_scene_beta(path, cap, name, bake_extra, 0.02);
}

/* The three views of the thick cloud — the sun's side (from below), 90° from it, and against it
 * (through the cloud toward the sun) — rendered by the reference (from scene_b, which has the same
 * cloud and light as scene_a) and by the bake's ray caster with scene_a and scene_b: each one's mean
 * |log(bake/reference)| over the views. */
static void three_views(const char *what, const char *tag, const char *scene_a, const char *name_a,
                        const char *scene_b, const char *name_b, double *err_a, double *err_b) {
    const char *eyes[3] = {"-3000,0,-500", "0,0,3000", "3000,0,500"};
    *err_a = *err_b = 0;
    for (int k = 0; k < 3; k++) {
        char t[64];
        snprintf(t, sizeof t, "%s_ref_%d", tag, k);
        double r = render(scene_b, "reference", eyes[k], "0,1600,0", "--spp 64 --seed 5", t);
        snprintf(t, sizeof t, "%s_a_%d", tag, k);
        double a = render(scene_a, "volume", eyes[k], "0,1600,0", "", t);
        snprintf(t, sizeof t, "%s_b_%d", tag, k);
        double b = render(scene_b, "volume", eyes[k], "0,1600,0", "", t);
        printf("light_beyond: %s, eye %s: reference %.4f, %s %.4f (x%.2f), %s %.4f (x%.2f)\n", what, eyes[k], r,
               name_a, a, a / r, name_b, b, b / r);
        CHECK(r > 0 && a > 0 && b > 0);
        *err_a += fabs(log(a / r)) / 3;
        *err_b += fabs(log(b / r)) / 3;
    }
    printf("light_beyond: %s, mean |log(bake/reference)|: %s %.3f, %s %.3f\n", what, name_a, *err_a, name_b, *err_b);
}

TEST(light_beyond, coarse_multiple_scattering_is_closer_to_the_reference) {
    char fine[1024], coarse[1024];
    thick_scene(fine, sizeof fine, "thick_fine", ", \"orders\": 8, \"pattern_radius\": 8");
    thick_scene(coarse, sizeof coarse, "thick_coarse", ", \"orders\": 8, \"pattern_radius\": 16, \"ms_voxels\": 24");
    double err_fine, err_coarse;
    three_views("thick cloud", "thick", fine, "fine grid", coarse, "coarse ms grid", &err_fine, &err_coarse);
    CHECK_MSG(err_coarse < err_fine, "coarse %g not better than fine %g", err_coarse, err_fine);
    CHECK_MSG(err_coarse < 0.6, "coarse ms grid mean |log ratio| %g", err_coarse); /* a factor of 1.8 */
}

/* bake.ms_photons (docs/light.md §9): in a cloud three times as thick (optical diameter about 60,
 * a real cumulus's) the pattern, even on the coarse grid, loses most of the light that scattered
 * many times and far, and has no multiple scattering of the ambient light; photons traced through
 * the cloud itself keep both. */
TEST(light_beyond, photons_are_closer_to_the_reference_in_a_thick_cloud) {
    char pat[1024], ph[1024];
    thick_scene_beta(pat, sizeof pat, "thick3_pattern", ", \"orders\": 8, \"pattern_radius\": 16, \"ms_voxels\": 24", 0.06);
    thick_scene_beta(ph, sizeof ph, "thick3_photons", ", \"orders\": 32, \"ms_voxels\": 24, \"ms_photons\": 100000", 0.06);
    double err_pat, err_ph;
    three_views("3x thick cloud", "thick3", pat, "pattern", ph, "photons", &err_pat, &err_ph);
    CHECK_MSG(err_ph < err_pat, "photons %g not better than the pattern %g", err_ph, err_pat);
    CHECK_MSG(err_ph < PHOTON_BOUND, "photons mean |log ratio| %g", err_ph);
}

/* bake.ms_phase "flux" (docs/light.md §9): the photons' net flux per cell gives ms a first-order
 * angular shape (P1), per baked view; in the thick cloud it is closer to the reference than the
 * photons' isotropic ms. */
TEST(light_beyond, flux_term_is_closer_than_isotropic_photons) {
    char iso[1024], fx[1024];
    thick_scene_beta(iso, sizeof iso, "thick3_iso", ", \"orders\": 32, \"ms_voxels\": 24, \"ms_photons\": 100000", 0.06);
    thick_scene_beta(fx, sizeof fx, "thick3_flux",
                     ", \"orders\": 32, \"ms_voxels\": 24, \"ms_photons\": 100000, \"ms_phase\": \"flux\"", 0.06);
    double err_iso, err_fx;
    three_views("3x thick cloud", "thick3f", iso, "isotropic photons", fx, "flux", &err_iso, &err_fx);
    CHECK_MSG(err_fx < err_iso, "flux %g not better than isotropic photons %g", err_fx, err_iso);
    CHECK_MSG(err_fx < FLUX_BOUND, "flux mean |log ratio| %g", err_fx);
}

/* bake.ms_phase "views" and bake.ms_peak "delta-m" (docs/light.md §10): the angular shape toward
 * each view (per-view tallies) or the forward peak carried with the direct light; in the thick
 * cloud both are closer to the reference than the flux term, the tallies closest. */
TEST(light_beyond, view_tallies_and_delta_m_are_closer_than_the_flux_term) {
    char fx[1024], vw[1024], dm[1024];
    thick_scene_beta(fx, sizeof fx, "thick3_flux2",
                     ", \"orders\": 32, \"ms_voxels\": 24, \"ms_photons\": 100000, \"ms_phase\": \"flux\"", 0.06);
    thick_scene_beta(vw, sizeof vw, "thick3_views",
                     ", \"orders\": 32, \"ms_voxels\": 24, \"ms_photons\": 100000, \"ms_phase\": \"views\"", 0.06);
    thick_scene_beta(dm, sizeof dm, "thick3_deltam",
                     ", \"orders\": 32, \"ms_voxels\": 24, \"ms_photons\": 100000, \"ms_phase\": \"flux\", "
                     "\"ms_peak\": \"delta-m\"", 0.06);
    double err_fx, err_vw, err_fx2, err_dm;
    three_views("3x thick cloud", "thick3v", fx, "flux", vw, "views", &err_fx, &err_vw);
    three_views("3x thick cloud", "thick3d", fx, "flux", dm, "delta-m", &err_fx2, &err_dm);
    CHECK_MSG(err_vw < err_fx, "views %g not better than flux %g", err_vw, err_fx);
    CHECK_MSG(err_dm < err_fx2, "delta-m %g not better than flux %g", err_dm, err_fx2);
    CHECK_MSG(err_vw < VIEWS_BOUND, "views mean |log ratio| %g", err_vw);
}

/* Each file of two bake folders (under the scratch directory) has the same bytes. */
static void same_files(const char *dir_a, const char *dir_b, const char *const *files, int n) {
    for (int i = 0; i < n; i++) {
        char pa[1200], pb[1200];
        snprintf(pa, sizeof pa, "%s/%s/%s", cu_test_tmpdir(), dir_a, files[i]);
        snprintf(pb, sizeof pb, "%s/%s/%s", cu_test_tmpdir(), dir_b, files[i]);
        size_t na = 0, nb = 0;
        char *da = cu_read_file(pa, &na, 0, NULL), *db = cu_read_file(pb, &nb, 0, NULL);
        CHECK_MSG(da && db && na == nb && memcmp(da, db, na) == 0, "%s differs between %s and %s", files[i], dir_a,
                  dir_b);
        free(da);
        free(db);
    }
}

/* Photons, the flux term and ambient light bake the same bytes with 1 and 2 threads (the bake's
 * workers and the photons' chunks), ring views and under view alike. */
TEST(light_beyond, photons_bake_the_same_bytes_for_any_thread_count) {
    char scene[1024];
    thick_scene_beta(scene, sizeof scene, "photons_threads",
                     ", \"orders\": 24, \"ms_voxels\": 16, \"ms_photons\": 6000, \"ms_phase\": \"flux\"", 0.03);
    char cmd[2048];
    for (int t = 1; t <= 2; t++) {
        snprintf(cmd, sizeof cmd, "bake %s --out %s/ph_threads_%d --threads %d --no-plan", scene, cu_test_tmpdir(), t, t);
        CHECK_EQ_INT(cu_test_run_cumulus(cmd, NULL, NULL), 0);
    }
    const char *files[] = {"view_000.png", "view_001.png", "view_002.png", "view_003.png", "under.png"};
    same_files("ph_threads_1/cloud_0_thick", "ph_threads_2/cloud_0_thick", files, 5);
    /* the per-view tallies and delta-M too */
    const char *extra[2] = {", \"ms_phase\": \"views\"", ", \"ms_phase\": \"flux\", \"ms_peak\": \"delta-m\""};
    for (int m = 0; m < 2; m++) {
        char bake[256];
        snprintf(bake, sizeof bake, ", \"orders\": 24, \"ms_voxels\": 16, \"ms_photons\": 6000%s", extra[m]);
        thick_scene_beta(scene, sizeof scene, m ? "peak_threads" : "views_threads", bake, 0.03);
        for (int t = 1; t <= 2; t++) {
            snprintf(cmd, sizeof cmd, "bake %s --out %s/%s_%d --threads %d --no-plan", scene, cu_test_tmpdir(),
                     m ? "pk_threads" : "vw_threads", t, t);
            CHECK_EQ_INT(cu_test_run_cumulus(cmd, NULL, NULL), 0);
        }
        same_files(m ? "pk_threads_1/cloud_0_thick" : "vw_threads_1/cloud_0_thick",
                   m ? "pk_threads_2/cloud_0_thick" : "vw_threads_2/cloud_0_thick", files, 5);
    }
}

TEST(light_beyond, options_off_by_default_bake_the_spec_model) {
    char a[1024], b[1024];
    snprintf(a, sizeof a, "%s/off_a.json", cu_test_tmpdir());
    write_text(a, "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},\n"
                  " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60},\n \"bake\": {\"views\": 2, \"resolution\": 24, \"voxels\": 24},\n"
                  " \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], \"extinction\": 0.01,\n"
                  "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300]}]}]}\n");
    snprintf(b, sizeof b, "%s/off_b.json", cu_test_tmpdir());
    write_text(b, "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2], \"ambient\": [0, 0]},\n"
                  " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60},\n \"bake\": {\"views\": 2, \"resolution\": 24, \"voxels\": 24, \"ms_voxels\": 0,\n"
                  "          \"ms_photons\": 0, \"pattern_far_radius\": 0, \"ms_phase\": \"isotropic\"},\n"
                  " \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], \"extinction\": 0.01,\n"
                  "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300]}]}]}\n");
    char cmd[4096], *out_a = NULL, *out_b = NULL;
    /* --no-plan: every product (no terrain: the plan would leave out the transmittance map) */
    snprintf(cmd, sizeof cmd, "bake %s --out %s/bake_a --json --no-plan", a, cu_test_tmpdir());
    CHECK_EQ_INT(cu_test_run_cumulus(cmd, &out_a, NULL), 0);
    snprintf(cmd, sizeof cmd, "bake %s --out %s/bake_b --json --no-plan", b, cu_test_tmpdir());
    CHECK_EQ_INT(cu_test_run_cumulus(cmd, &out_b, NULL), 0);
    free(out_a);
    free(out_b);
    const char *files[] = {"view_000.png", "view_001.png", "under.png", "transmittance.png"};
    same_files("bake_a/cloud_0_a", "bake_b/cloud_0_a", files, 4);
    /* out of range is bad input (exit 2, naming the key) */
    char bad[1024];
    snprintf(bad, sizeof bad, "%s/bad.json", cu_test_tmpdir());
    write_text(bad, "{\"version\": 1, \"sun\": {\"direction\": [0, 1, 0], \"ambient\": [-1, 0]},\n"
                    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60},\n \"clouds\": []}\n");
    char *err = NULL;
    snprintf(cmd, sizeof cmd, "bake %s --out %s/bake_bad", bad, cu_test_tmpdir());
    CHECK_EQ_INT(cu_test_run_cumulus(cmd, NULL, &err), 2);
    CHECK_MSG(err && strstr(err, "ambient"), "message: %s", err ? err : "");
    free(err);
}
