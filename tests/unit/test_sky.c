/* test_sky.c — the analytic clear sky (sky.h): finite everywhere, continuous (also across the
 * horizon and across sunset), brighter toward the sun, darker and redder for a low sun, the
 * Preetham zenith luminance, and the SH irradiance against brute-force integration. */
#include <string.h>

#include "core/rng.h"
#include "terrain/sky.h"
#include "tests/test.h"

static double lum(const double c[3]) { return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]; }

static cu_v3 sun_at(double elev_deg, double azim_deg) {
    double e = elev_deg * CU_DEG, a = azim_deg * CU_DEG;
    return cu_v3_make(cos(e) * cos(a), sin(e), cos(e) * sin(a));
}

static cu_v3 rand_dir(cu_rng *r) {
    double y = 2 * cu_rng_f64(r) - 1, p = 2 * CU_PI * cu_rng_f64(r), s = sqrt(1 - y * y);
    return cu_v3_make(s * cos(p), y, s * sin(p));
}

TEST(sky, finite_everywhere) {
    const cu_v3 suns[] = {sun_at(60, 20), sun_at(0, 0), sun_at(-1e-9, 10), sun_at(-30, 0), sun_at(90, 0),
                          sun_at(-90, 0), cu_v3_make(0, 0, 0), cu_v3_make(NAN, 1, 0), cu_v3_make(INFINITY, 0, 0),
                          cu_v3_make(1e-300, 1e-300, 0)};
    const double turb[] = {0, 1, 1.7, 3, 10, 50, NAN};
    cu_rng r = cu_rng_seed(3, 1);
    int bad = 0;
    for (size_t k = 0; k < sizeof suns / sizeof suns[0]; k++)
        for (size_t t = 0; t < sizeof turb / sizeof turb[0]; t++) {
            cu_sky_desc d = {turb[t], 0};
            cu_sky s;
            cu_sky_setup(&s, &d, suns[k]);
            for (int i = 0; i < 600; i++) {
                cu_v3 v = i < 6 ? (cu_v3[]){{0, 1, 0}, {0, -1, 0}, {1, 0, 0}, {0, 0, 0}, {NAN, 0, 0}, s.sun}[i]
                                : rand_dir(&r);
                double c[3], e[3], a[3];
                cu_sky_radiance(&s, v, c);
                cu_sky_irradiance(&s, v, e);
                cu_sky_ambient(&s, v, a);
                for (int ch = 0; ch < 3; ch++)
                    if (!(isfinite(c[ch]) && c[ch] >= 0 && isfinite(e[ch]) && e[ch] >= 0 && isfinite(a[ch]) && a[ch] >= 0))
                        bad++;
            }
        }
    CHECK_EQ_INT(bad, 0);
}

TEST(sky, continuous_in_direction_horizon_and_sunset) {
    cu_rng r = cu_rng_seed(4, 2);
    const double elev[] = {70, 30, 5, 0.5, -2};
    double worst = 0;
    for (int k = 0; k < 5; k++) {
        cu_sky s;
        cu_sky_setup(&s, NULL, sun_at(elev[k], 37));
        for (int i = 0; i < 4000; i++) {
            cu_v3 a = rand_dir(&r);
            cu_v3 b = cu_v3_norm(cu_v3_add(a, cu_v3_scale(rand_dir(&r), 1e-5)));
            double ca[3], cb[3];
            cu_sky_radiance(&s, a, ca);
            cu_sky_radiance(&s, b, cb);
            for (int c = 0; c < 3; c++) worst = fmax(worst, fabs(ca[c] - cb[c]));
        }
        /* Across the horizon. */
        for (int j = 0; j < 36; j++) {
            double p = j * 10 * CU_DEG, ca[3], cb[3];
            cu_sky_radiance(&s, cu_v3_make(cos(p), 1e-9, sin(p)), ca);
            cu_sky_radiance(&s, cu_v3_make(cos(p), -1e-9, sin(p)), cb);
            for (int c = 0; c < 3; c++) CHECK_NEAR(ca[c], cb[c], 1e-6);
        }
    }
    /* The steepest variation is the circumsolar peak: |dL/dθ| < 100 per radian, so 1e-5 rad
     * of direction moves L by < 1e-3. */
    CHECK_MSG(worst < 1e-3, "largest change for a 1e-5 rad step: %.3g", worst);
    /* Across sunset: sun 1e-6° above vs below the horizon. */
    cu_sky up, dn;
    cu_sky_setup(&up, NULL, sun_at(1e-6, 0));
    cu_sky_setup(&dn, NULL, sun_at(-1e-6, 0));
    for (int i = 0; i < 200; i++) {
        cu_v3 v = rand_dir(&r);
        double ca[3], cb[3];
        cu_sky_radiance(&up, v, ca);
        cu_sky_radiance(&dn, v, cb);
        for (int c = 0; c < 3; c++) CHECK_NEAR(ca[c], cb[c], 1e-5);
    }
}

TEST(sky, brighter_toward_the_sun) {
    for (double e = 2; e <= 85; e += 7)
        for (double az = 0; az < 360; az += 45) {
            cu_sky s;
            cu_sky_setup(&s, NULL, sun_at(e, az));
            double near[3], far[3];
            cu_sky_radiance(&s, sun_at(e + 3, az), near);    /* 3° above the sun */
            cu_sky_radiance(&s, sun_at(e + 3, az + 180), far); /* same elevation, opposite azimuth */
            CHECK_MSG(lum(near) > 1.5 * lum(far), "sun %.0f/%.0f: near %.3f far %.3f", e, az, lum(near), lum(far));
        }
}

TEST(sky, low_sun_darker_and_redder_and_night_dark) {
    double prev = 1e9, zen[3];
    for (double e = 85; e >= -20; e -= 5) {
        cu_sky s;
        cu_sky_setup(&s, NULL, sun_at(e, 0));
        cu_sky_radiance(&s, cu_v3_make(0, 1, 0), zen);
        CHECK_MSG(lum(zen) < prev, "zenith not darker at sun %.0f: %.4f", e, lum(zen));
        prev = lum(zen);
    }
    CHECK(lum(zen) < 0.01 * 0.1); /* 20° after sunset */
    cu_sky hi, lo;
    cu_sky_setup(&hi, NULL, sun_at(60, 0));
    cu_sky_setup(&lo, NULL, sun_at(4, 0));
    double h[3], l[3];
    cu_sky_radiance(&hi, sun_at(5, 0), h); /* toward the sun, near the horizon */
    cu_sky_radiance(&lo, sun_at(5, 0), l);
    CHECK_MSG(l[0] / (l[2] + 1e-9) > 2 * h[0] / h[2], "R/B low %.3f high %.3f", l[0] / l[2], h[0] / h[2]);
    /* Below the horizon darker than at it. */
    double a[3], b[3];
    cu_sky_radiance(&hi, cu_v3_make(1, 0, 0), a);
    cu_sky_radiance(&hi, cu_v3_make(1, -0.5, 0), b);
    CHECK(lum(b) < 0.2 * lum(a));
}

TEST(sky, midday_scale_and_preetham_zenith) {
    cu_sky s;
    cu_sky_setup(&s, NULL, sun_at(60, 0));
    /* Hemisphere mean luminance in the brief's 0.3–0.8 band. */
    double sum = 0;
    int n = 0;
    for (int i = 0; i < 45; i++)
        for (int j = 0; j < 90; j++) {
            double th = (i + 0.5) * CU_DEG * 2, ph = (j + 0.5) * CU_DEG * 4, c[3];
            cu_sky_radiance(&s, cu_v3_make(sin(th) * cos(ph), cos(th), sin(th) * sin(ph)), c);
            sum += lum(c) * sin(th);
            n++;
            (void)n;
        }
    double norm = 0;
    for (int i = 0; i < 45; i++) norm += 90 * sin((i + 0.5) * CU_DEG * 2);
    double mean = sum / norm;
    CHECK_MSG(mean > 0.3 && mean < 0.8, "mid-day hemisphere mean %.3f", mean);
    /* Zenith luminance = exposure·Yz with Preetham's formula, computed here independently
     * (T = 3, θs = 30°): sRGB luminance of the output equals Y when nothing is clamped. */
    double T = 3, ts = 30 * CU_DEG;
    double chi = (4.0 / 9.0 - T / 120.0) * (CU_PI - 2 * ts);
    double yz = (4.0453 * T - 4.9710) * tan(chi) - 0.2155 * T + 2.4192;
    double z[3];
    cu_sky_radiance(&s, cu_v3_make(0, 1, 0), z);
    CHECK_NEAR(lum(z), 0.04 * yz, 2e-3 * yz * 0.04);
}

/* Brute-force ∫ L max(0, n·ω) dω. */
static void brute_irradiance(const cu_sky *s, cu_v3 nrm, double e[3]) {
    e[0] = e[1] = e[2] = 0;
    const int NT = 360, NP = 720;
    for (int i = 0; i < NT; i++) {
        double th = (i + 0.5) * CU_PI / NT, st = sin(th);
        for (int j = 0; j < NP; j++) {
            double ph = (j + 0.5) * 2 * CU_PI / NP;
            cu_v3 w = cu_v3_make(st * cos(ph), cos(th), st * sin(ph));
            double c = cu_v3_dot(w, nrm);
            if (c <= 0) continue;
            double L[3];
            cu_sky_radiance(s, w, L);
            for (int k = 0; k < 3; k++) e[k] += L[k] * c * st * (CU_PI / NT) * (2 * CU_PI / NP);
        }
    }
}

TEST(sky, irradiance_matches_integral) {
    const double elev[] = {60, 15};
    for (int k = 0; k < 2; k++) {
        cu_sky s;
        cu_sky_setup(&s, NULL, sun_at(elev[k], 0));
        double up[3];
        brute_irradiance(&s, cu_v3_make(0, 1, 0), up);
        const cu_v3 normals[] = {{0, 1, 0}, {0.7071, 0.7071, 0}, {-0.7071, 0.7071, 0}, {0, 0.7071, 0.7071}, {1, 0, 0}};
        for (int i = 0; i < 5; i++) {
            double ref[3], sh[3];
            brute_irradiance(&s, normals[i], ref);
            cu_sky_irradiance(&s, normals[i], sh);
            for (int c = 0; c < 3; c++)
                CHECK_MSG(fabs(sh[c] - ref[c]) < 0.06 * up[c], "sun %.0f n%d ch%d: SH %.4f vs %.4f (up %.4f)", elev[k], i, c,
                          sh[c], ref[c], up[c]);
        }
        /* Toward the sun's side receives more sky light than away from it. */
        double to[3], away[3];
        cu_sky_irradiance(&s, normals[1], to);
        cu_sky_irradiance(&s, normals[2], away);
        CHECK(lum(to) > lum(away));
        /* The ambient is the same field rescaled to the physical sky/sun ratio. */
        double amb[3], e[3];
        cu_sky_ambient(&s, normals[0], amb);
        cu_sky_irradiance(&s, normals[0], e);
        CHECK_NEAR(amb[1], e[1] * CU_SKY_PHYSICAL_SCALE / 0.04, 1e-12);
        if (k == 0) CHECK_MSG(lum(amb) > 0.1 && lum(amb) < 0.5, "ambient/sun ratio %.3f", lum(amb) / sin(60 * CU_DEG));
    }
}
