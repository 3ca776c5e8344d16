/* sky.h — the analytic clear sky behind everything, and its irradiance for terrain lighting.
 *
 * This is the CPU reference of the sky: the GLSL sky shader mirrors cu_sky_radiance, and the
 * CPU renderers use it as background. The model is Preetham, Shirley & Smits 1999 ("A Practical
 * Analytic Model for Daylight"), luminance and chromaticity only (no spectral sun), extended
 * below the horizon and after sunset so it is defined, finite and continuous everywhere.
 *
 * Formula (θ = view zenith angle, γ = angle between view and sun, θs = sun zenith angle, T =
 * turbidity, all angles in radians):
 *   Perez:  F(θ, γ) = (1 + A·exp(B / c)) · (1 + C·exp(D·γ) + E·cos²γ),  c = max(cos θ, 0.001)
 *   with, for the three channels (Y, x, y),
 *     Y: A = 0.1787T−1.4630, B = −0.3554T+0.4275, C = −0.0227T+5.3251, D = 0.1206T−2.5771, E = −0.0670T+0.3703
 *     x: A = −0.0193T−0.2592, B = −0.0665T+0.0008, C = −0.0004T+0.2125, D = −0.0641T−0.8989, E = −0.0033T+0.0452
 *     y: A = −0.0167T−0.2608, B = −0.0950T+0.0092, C = −0.0079T+0.2102, D = −0.0441T−1.6537, E = −0.0109T+0.0529
 *   Zenith: χ = (4/9 − T/120)(π − 2θs);  Yz = (4.0453T − 4.9710)·tan χ − 0.2155T + 2.4192  [kcd/m²]
 *     xz = (T², T, 1) · [0.00166 −0.00375 0.00209 0; −0.02903 0.06377 −0.03202 0.00394;
 *                        0.11693 −0.21196 0.06052 0.25886] · (θs³, θs², θs, 1)
 *     yz = same with [0.00275 −0.00610 0.00317 0; −0.04214 0.08970 −0.04153 0.00516;
 *                     0.15346 −0.26756 0.06670 0.26688]
 *   Channel value: V(θ, γ) = Vz · F_V(θ, γ) / F_V(0, θs) for V in (Y, x, y).
 *   Colour: X = x/y·Y, Z = (1−x−y)/y·Y, then linear sRGB (D65):
 *     R = 3.2404542X − 1.5371385Y − 0.4985314Z, G = −0.9692660X + 1.8760108Y + 0.0415560Z,
 *     B = 0.0556434X − 0.2040259Y + 1.0572252Z, each clamped to ≥ 0,
 *   times `exposure` (default 0.04 per kcd/m²: with the sun 60° high the zenith is about
 *   (0.29, 0.42, 0.76) and the hemisphere mean about (0.29, 0.41, 0.69); see test_sky).
 * Extensions (so it is defined for every input):
 *   - T is clamped to [1.7, 10] (Preetham's fitted range; Yz stays positive there).
 *   - Sun below the horizon (elevation es < 0): the sky is evaluated for the sun moved onto the
 *     horizon at the same azimuth (θs = 90°) and multiplied by night(es) = exp(es / 3°), so it
 *     dims continuously after sunset (about 0.25% at −18°). A degenerate sun vector (zero or not
 *     finite) means the sun at the zenith.
 *   - View below the horizon (d.y < 0): the value at the horizon (θ = 90°, same azimuth) times
 *     0.1 + 0.9·exp(d.y / 0.05): dark ground-ish below the horizon, continuous at d.y = 0.
 *   - A zero or non-finite view direction is treated as the zenith.
 * Ambient: cu_sky_irradiance(n) = ∫ L(ω)·max(0, n·ω) dω over the whole sphere (the below-horizon
 * part acts as the ground), from a 9-coefficient spherical-harmonic projection of L computed once
 * in cu_sky_setup (Ramamoorthi & Hanrahan 2001 irradiance formula), so a terrain shader needs
 * only the 9 RGB coefficients (cu_sky.sh). It is in the units of the displayed radiance.
 * For terrain lighting next to a sun of irradiance I0, use cu_sky_ambient: the same irradiance
 * rescaled by CU_SKY_PHYSICAL_SCALE / exposure, i.e. as if sky luminance were converted with
 * 0.01 per kcd/m² (a clear-sky sun of irradiance 1 ≈ 100 klux), which keeps the physical
 * sky-to-sun ratio (≈ 0.25 with the sun 60° high); multiply by I0. A Lambert surface of albedo
 * ρ then reflects ρ/π·(I0·max(0, n·L)·shadow + ambient).
 */
#ifndef CU_SKY_H
#define CU_SKY_H

#include "core/cmath.h"

#define CU_SKY_PHYSICAL_SCALE 0.01 /* per kcd/m²: the scale of cu_sky_ambient */

/* The display exposure of a frame: cu_sky_radiance is already at display scale (exposure per
 * kcd/m²), while clouds and terrain are in physical units of the sun's irradiance I0 (sky
 * luminance × CU_SKY_PHYSICAL_SCALE). Every renderer multiplies cloud and terrain radiance by
 * this factor (4 with the defaults) before compositing over the sky, so a cloud and the sky keep
 * their physical brightness ratio in the picture. Float dumps (PFM) stay physical. */
#define CU_SKY_DISPLAY_EXPOSURE(sky) ((sky)->exposure / CU_SKY_PHYSICAL_SCALE)

typedef struct cu_sky_desc {
    double turbidity; /* 0 = default 3 (clear); clamped to [1.7, 10] */
    double exposure;  /* 0 = default 0.04 per kcd/m² (display scale of cu_sky_radiance) */
} cu_sky_desc;

/* A sky for one sun direction: everything that does not depend on the view direction. */
typedef struct cu_sky {
    double turbidity, exposure;
    cu_v3 sun;             /* unit, toward the sun, as given (or the zenith if degenerate) */
    cu_v3 sun_eval;        /* the sun used by the Perez terms (moved onto the horizon at night) */
    double theta_s;        /* zenith angle of sun_eval */
    double night;          /* the after-sunset factor, 1 by day */
    double perez[3][5];    /* A..E for Y, x, y */
    double zenith[3];      /* Yz, xz, yz */
    double norm[3];        /* 1 / F(0, θs) per channel */
    double sh[9][3];       /* irradiance SH coefficients (already convolved with the cosine lobe) */
} cu_sky;

/* Fill the defaults in (zero means default) and return the resolved description. */
cu_sky_desc cu_sky_desc_resolve(const cu_sky_desc *d);
/* Prepare the sky for a sun direction (need not be unit). d may be NULL (defaults). */
void cu_sky_setup(cu_sky *s, const cu_sky_desc *d, cu_v3 sun_direction);
/* Linear RGB radiance seen looking along `dir` (need not be unit). Always finite, >= 0. */
void cu_sky_radiance(const cu_sky *s, cu_v3 dir, double rgb[3]);
/* Sky irradiance on a surface with unit normal n (see the file comment). Finite, >= 0. */
void cu_sky_irradiance(const cu_sky *s, cu_v3 n, double rgb[3]);
/* Ambient sky irradiance for terrain lighting beside a sun of irradiance 1 (see above). */
void cu_sky_ambient(const cu_sky *s, cu_v3 n, double rgb[3]);

#endif
