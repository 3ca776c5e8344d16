/* sky.c — Preetham 1999 clear sky with the extensions documented in sky.h (the scene's
 * background and the ambient term of the terrain's lighting, paper §6 "pseudo outdoor scene").
 *
 * Why Preetham: it is analytic (a few exps per pixel, mirrored 1:1 by the GLSL sky), follows the
 * sun (circumsolar brightening, darker and redder skies for a low sun) and is the model most
 * readers can check against the published paper. Every constant here is the one in sky.h.
 */
#include "terrain/sky.h"

#include <math.h>
#include <string.h>

#define SKY_MIN_COS 0.001
#define SKY_NIGHT_DEG 3.0
#define SKY_GROUND_FLOOR 0.1
#define SKY_GROUND_FALLOFF 0.05

cu_sky_desc cu_sky_desc_resolve(const cu_sky_desc *d) {
    cu_sky_desc r = {0, 0};
    if (d) r = *d;
    if (!(r.turbidity > 0) || !isfinite(r.turbidity)) r.turbidity = 3.0;
    r.turbidity = cu_clamp(r.turbidity, 1.7, 10.0);
    if (!(r.exposure > 0) || !isfinite(r.exposure)) r.exposure = 0.04;
    return r;
}

static double perez(const double c[5], double cos_theta, double gamma, double cos_gamma) {
    double ct = cos_theta > SKY_MIN_COS ? cos_theta : SKY_MIN_COS;
    return (1.0 + c[0] * exp(c[1] / ct)) * (1.0 + c[2] * exp(c[3] * gamma) + c[4] * cos_gamma * cos_gamma);
}

static cu_v3 safe_unit(cu_v3 v) {
    if (!isfinite(v.x) || !isfinite(v.y) || !isfinite(v.z)) return cu_v3_make(0, 1, 0);
    double l = cu_v3_len(v);
    if (!(l > 1e-300) || !isfinite(l)) return cu_v3_make(0, 1, 0);
    return cu_v3_scale(v, 1.0 / l);
}

/* The Preetham sky for a view direction at or above the horizon (d unit, d.y >= 0). */
static void radiance_above(const cu_sky *s, cu_v3 d, double rgb[3]) {
    double cg = cu_clamp(cu_v3_dot(d, s->sun_eval), -1.0, 1.0);
    double g = acos(cg);
    double v[3];
    for (int c = 0; c < 3; c++) v[c] = s->zenith[c] * perez(s->perez[c], d.y, g, cg) * s->norm[c];
    double Y = v[0] > 0 ? v[0] : 0, x = v[1], y = v[2] > 1e-6 ? v[2] : 1e-6;
    double X = x / y * Y, Z = (1.0 - x - y) / y * Y;
    double r = 3.2404542 * X - 1.5371385 * Y - 0.4985314 * Z;
    double gg = -0.9692660 * X + 1.8760108 * Y + 0.0415560 * Z;
    double b = 0.0556434 * X - 0.2040259 * Y + 1.0572252 * Z;
    double k = s->exposure * s->night;
    rgb[0] = r > 0 ? r * k : 0;
    rgb[1] = gg > 0 ? gg * k : 0;
    rgb[2] = b > 0 ? b * k : 0;
}

void cu_sky_radiance(const cu_sky *s, cu_v3 dir, double rgb[3]) {
    cu_v3 d = safe_unit(dir);
    if (d.y >= 0) {
        radiance_above(s, d, rgb);
        return;
    }
    /* Below the horizon: the horizon value at this azimuth, dimmed toward a dark floor. */
    double hl = sqrt(d.x * d.x + d.z * d.z);
    cu_v3 h = hl > 1e-12 ? cu_v3_make(d.x / hl, 0, d.z / hl) : cu_v3_make(1, 0, 0);
    radiance_above(s, h, rgb);
    double f = SKY_GROUND_FLOOR + (1.0 - SKY_GROUND_FLOOR) * exp(d.y / SKY_GROUND_FALLOFF);
    for (int c = 0; c < 3; c++) rgb[c] *= f;
}

/* Real spherical harmonics up to l = 2 (any orthonormal real basis works with the irradiance
 * convolution, which only depends on l). */
static void sh_basis(cu_v3 n, double y[9]) {
    y[0] = 0.282094791773878;
    y[1] = 0.488602511902920 * n.y;
    y[2] = 0.488602511902920 * n.z;
    y[3] = 0.488602511902920 * n.x;
    y[4] = 1.092548430592079 * n.x * n.y;
    y[5] = 1.092548430592079 * n.y * n.z;
    y[6] = 0.315391565252520 * (3.0 * n.z * n.z - 1.0);
    y[7] = 1.092548430592079 * n.x * n.z;
    y[8] = 0.546274215296040 * (n.x * n.x - n.y * n.y);
}

void cu_sky_setup(cu_sky *s, const cu_sky_desc *d, cu_v3 sun_direction) {
    memset(s, 0, sizeof *s);
    cu_sky_desc r = cu_sky_desc_resolve(d);
    const double T = r.turbidity;
    s->turbidity = T;
    s->exposure = r.exposure;
    s->sun = safe_unit(sun_direction);
    s->sun_eval = s->sun;
    s->night = 1.0;
    if (s->sun.y < 0) {
        double es = asin(cu_clamp(s->sun.y, -1.0, 0.0)) / CU_DEG;
        s->night = exp(es / SKY_NIGHT_DEG);
        double hl = sqrt(s->sun.x * s->sun.x + s->sun.z * s->sun.z);
        s->sun_eval = hl > 1e-12 ? cu_v3_make(s->sun.x / hl, 0, s->sun.z / hl) : cu_v3_make(1, 0, 0);
    }
    const double ts = acos(cu_clamp(s->sun_eval.y, 0.0, 1.0));
    s->theta_s = ts;
    const double P[3][5] = {
        {0.1787 * T - 1.4630, -0.3554 * T + 0.4275, -0.0227 * T + 5.3251, 0.1206 * T - 2.5771, -0.0670 * T + 0.3703},
        {-0.0193 * T - 0.2592, -0.0665 * T + 0.0008, -0.0004 * T + 0.2125, -0.0641 * T - 0.8989, -0.0033 * T + 0.0452},
        {-0.0167 * T - 0.2608, -0.0950 * T + 0.0092, -0.0079 * T + 0.2102, -0.0441 * T - 1.6537, -0.0109 * T + 0.0529},
    };
    memcpy(s->perez, P, sizeof P);
    const double chi = (4.0 / 9.0 - T / 120.0) * (CU_PI - 2.0 * ts);
    s->zenith[0] = (4.0453 * T - 4.9710) * tan(chi) - 0.2155 * T + 2.4192;
    const double t3 = ts * ts * ts, t2 = ts * ts, T2 = T * T;
    s->zenith[1] = T2 * (0.00166 * t3 - 0.00375 * t2 + 0.00209 * ts) +
                   T * (-0.02903 * t3 + 0.06377 * t2 - 0.03202 * ts + 0.00394) +
                   (0.11693 * t3 - 0.21196 * t2 + 0.06052 * ts + 0.25886);
    s->zenith[2] = T2 * (0.00275 * t3 - 0.00610 * t2 + 0.00317 * ts) +
                   T * (-0.04214 * t3 + 0.08970 * t2 - 0.04153 * ts + 0.00516) +
                   (0.15346 * t3 - 0.26756 * t2 + 0.06670 * ts + 0.26688);
    for (int c = 0; c < 3; c++) s->norm[c] = 1.0 / perez(s->perez[c], 1.0, ts, cos(ts));

    /* Project L onto SH by midpoint quadrature, then convolve with the clamped cosine. */
    enum { NT = 64, NP = 128 };
    double L[9][3] = {{0}};
    for (int i = 0; i < NT; i++) {
        double th = (i + 0.5) * CU_PI / NT, st = sin(th), ct = cos(th);
        double dw = st * (CU_PI / NT) * (2.0 * CU_PI / NP);
        for (int j = 0; j < NP; j++) {
            double ph = (j + 0.5) * 2.0 * CU_PI / NP;
            cu_v3 w = cu_v3_make(st * cos(ph), ct, st * sin(ph));
            double rad[3], y[9];
            cu_sky_radiance(s, w, rad);
            sh_basis(w, y);
            for (int k = 0; k < 9; k++)
                for (int c = 0; c < 3; c++) L[k][c] += rad[c] * y[k] * dw;
        }
    }
    const double A[9] = {CU_PI, 2.0 * CU_PI / 3.0, 2.0 * CU_PI / 3.0, 2.0 * CU_PI / 3.0, CU_PI / 4.0,
                         CU_PI / 4.0, CU_PI / 4.0, CU_PI / 4.0, CU_PI / 4.0};
    for (int k = 0; k < 9; k++)
        for (int c = 0; c < 3; c++) s->sh[k][c] = A[k] * L[k][c];
}

void cu_sky_irradiance(const cu_sky *s, cu_v3 n, double rgb[3]) {
    double y[9];
    sh_basis(safe_unit(n), y);
    for (int c = 0; c < 3; c++) {
        double e = 0;
        for (int k = 0; k < 9; k++) e += s->sh[k][c] * y[k];
        rgb[c] = e > 0 ? e : 0;
    }
}

void cu_sky_ambient(const cu_sky *s, cu_v3 n, double rgb[3]) {
    cu_sky_irradiance(s, n, rgb);
    for (int c = 0; c < 3; c++) rgb[c] *= CU_SKY_PHYSICAL_SCALE / s->exposure;
}
