/* test_solar.c — the solar position helper (systems/solar) against published values:
 * the declination at the solstices (±23.44°, the obliquity of the ecliptic, 2000–2030) and its
 * zero crossings at the equinoxes (March 20, day 79–80; September 22–23, day 265–266), the
 * extremes of the equation of time (+16.4 min about November 3, −14.2 min about February 12;
 * Astronomical Almanac), the noon elevation 90° − |φ − δ|, the sunrise hour angle
 * cos h0 = −tan φ tan δ, the axes of docs/contract.md §1.1 (+x east, −z north), the polar day and
 * night (a sun below the horizon has y < 0, never NaN), latitude ±90 and days 1 and 366.
 * Tolerances: Spencer's series is good to 0.0006 rad (0.035°) in δ and about 0.6 min in the
 * equation of time; the tests allow 0.1° and 0.6 min. */
#include <math.h>

#include "solar/solar.h"
#include "tests/test.h"

static const double DEG = 3.14159265358979323846 / 180.0;

static double decl_at_noon(int day) { return cu_solar_declination(cu_solar_fractional_year(day, 12.0)) / DEG; }
static double eot_at_noon(int day) { return cu_solar_equation_of_time(cu_solar_fractional_year(day, 12.0)); }

TEST(solar, solstice_declination) {
    /* June 21 (day 172) and December 21 (day 355): the extremes of δ, ±23.44°. */
    CHECK_NEAR(decl_at_noon(172), 23.44, 0.1);
    CHECK_NEAR(decl_at_noon(355), -23.44, 0.1);
    double hi = -90, lo = 90;
    int dhi = 0, dlo = 0;
    for (int d = 1; d <= 365; d++) {
        double v = decl_at_noon(d);
        if (v > hi) hi = v, dhi = d;
        if (v < lo) lo = v, dlo = d;
    }
    CHECK_NEAR(hi, 23.44, 0.1);
    CHECK_NEAR(lo, -23.44, 0.1);
    CHECK_MSG(dhi >= 169 && dhi <= 175, "max declination on day %d", dhi);
    CHECK_MSG(dlo >= 352 && dlo <= 358, "min declination on day %d", dlo);
}

TEST(solar, equinox_declination_crosses_zero) {
    int up = 0, down = 0;
    for (int d = 1; d < 365; d++) {
        if (decl_at_noon(d) < 0 && decl_at_noon(d + 1) >= 0) up = d;
        if (decl_at_noon(d) > 0 && decl_at_noon(d + 1) <= 0) down = d;
    }
    CHECK_MSG(up >= 78 && up <= 81, "March equinox after day %d", up);
    CHECK_MSG(down >= 264 && down <= 267, "September equinox after day %d", down);
    CHECK(fabs(decl_at_noon(80)) < 0.8);
    CHECK(fabs(decl_at_noon(266)) < 0.8);
}

TEST(solar, equation_of_time_extremes) {
    double hi = -100, lo = 100;
    int dhi = 0, dlo = 0;
    for (int d = 1; d <= 365; d++) {
        double v = eot_at_noon(d);
        if (v > hi) hi = v, dhi = d;
        if (v < lo) lo = v, dlo = d;
    }
    CHECK_NEAR(hi, 16.4, 0.6);
    CHECK_NEAR(lo, -14.2, 0.6);
    CHECK_MSG(dhi >= 300 && dhi <= 312, "EoT max on day %d", dhi); /* about November 3 = day 307 */
    CHECK_MSG(dlo >= 37 && dlo <= 48, "EoT min on day %d", dlo);   /* about February 12 = day 43 */
}

/* The hour of mean solar time at which the sun crosses the meridian (true solar noon). */
static double solar_noon(int day) { return 12.0 - eot_at_noon(day) / 60.0; }

TEST(solar, noon_elevation) {
    const double lats[] = {-89, -60, -23.44, 0, 23.44, 40, 51.48, 66.56, 89};
    const int days[] = {1, 43, 80, 172, 266, 307, 355, 366};
    double worst = 0;
    for (size_t i = 0; i < sizeof lats / sizeof lats[0]; i++)
        for (size_t k = 0; k < sizeof days / sizeof days[0]; k++) {
            cu_solar s;
            CHECK(cu_solar_at(solar_noon(days[k]), lats[i], days[k], &s));
            double want = 90.0 - fabs(lats[i] - s.declination_deg);
            double e = fabs(s.elevation_deg - want);
            if (e > worst) worst = e;
            CHECK(fabs(s.hour_angle_deg) < 0.01);
        }
    CHECK_MSG(worst < 0.01, "noon elevation off by %g deg", worst);
    /* Greenwich (51.48 N, on its zone meridian) at 12:00 on June 21: 90 − (51.48 − 23.44) = 61.96°. */
    cu_solar g;
    CHECK(cu_solar_at(12.0, 51.48, 172, &g));
    CHECK_NEAR(g.elevation_deg, 61.96, 0.15);
}

TEST(solar, sunrise_hour_angle) {
    const double lats[] = {-50, -20, 0, 20, 40, 60};
    const int days[] = {20, 80, 172, 266, 355};
    double worst = 0;
    for (size_t i = 0; i < sizeof lats / sizeof lats[0]; i++)
        for (size_t k = 0; k < sizeof days / sizeof days[0]; k++) {
            double d = decl_at_noon(days[k]) * DEG, phi = lats[i] * DEG;
            double h0 = acos(-tan(phi) * tan(d)) / DEG; /* degrees */
            for (int side = -1; side <= 1; side += 2) {
                cu_solar s;
                CHECK(cu_solar_at(solar_noon(days[k]) + side * h0 / 15.0, lats[i], days[k], &s));
                if (fabs(s.elevation_deg) > worst) worst = fabs(s.elevation_deg);
                /* sunrise east of the meridian (x > 0 at sunrise, morning), sunset west */
                CHECK(side < 0 ? s.direction[0] > 0 : s.direction[0] < 0);
            }
        }
    /* δ changes by at most 0.2° in the quarter day between noon and sunrise */
    CHECK_MSG(worst < 0.25, "elevation at the sunrise hour angle %g deg", worst);
    /* Day length at 40 N on the June solstice without refraction: 2·h0/15 = 14.84 h. */
    double h0 = acos(-tan(40 * DEG) * tan(decl_at_noon(172) * DEG)) / DEG;
    CHECK_NEAR(2 * h0 / 15, 14.84, 0.03);
}

TEST(solar, axes_east_and_north) {
    cu_solar s;
    /* equinox, 45 N: morning sun in the east (+x), noon sun in the south (+z) */
    CHECK(cu_solar_at(8.0, 45, 80, &s));
    CHECK(s.direction[0] > 0.5 && s.direction[1] > 0);
    CHECK(s.azimuth_deg > 60 && s.azimuth_deg < 120);
    CHECK(cu_solar_at(solar_noon(80), 45, 80, &s));
    CHECK(s.direction[2] > 0.6 && fabs(s.direction[0]) < 1e-3);
    CHECK_NEAR(s.azimuth_deg, 180, 0.1);
    /* 45 S: noon sun in the north (−z) */
    CHECK(cu_solar_at(solar_noon(80), -45, 80, &s));
    CHECK(s.direction[2] < -0.6);
    /* unit length everywhere */
    double worst = 0;
    for (int d = 1; d <= 366; d += 5)
        for (int lat = -90; lat <= 90; lat += 15)
            for (double h = 0; h <= 24; h += 0.5) {
                CHECK(cu_solar_at(h, lat, d, &s));
                double l = sqrt(s.direction[0] * s.direction[0] + s.direction[1] * s.direction[1] +
                                s.direction[2] * s.direction[2]);
                if (!(fabs(l - 1) <= worst)) worst = fabs(l - 1);
                if (!isfinite(l)) worst = INFINITY;
                CHECK(isfinite(s.elevation_deg) && isfinite(s.azimuth_deg));
                CHECK_NEAR(s.direction[1], sin(s.elevation_deg * DEG), 1e-12);
            }
    CHECK_MSG(worst < 1e-12, "|dir| - 1 = %g", worst);
}

TEST(solar, polar_day_and_night) {
    int night_bad = 0, day_bad = 0;
    for (double h = 0; h <= 24; h += 0.25) {
        cu_solar s;
        CHECK(cu_solar_at(h, 80, 355, &s)); /* polar night: lowest −(23.44 − 10) at midnight, highest −13.4 */
        if (!(s.direction[1] < 0 && isfinite(s.direction[0]) && isfinite(s.direction[2]))) night_bad++;
        CHECK(cu_solar_at(h, 80, 172, &s)); /* midnight sun: at least 23.44 − 10 = 13.4° up */
        if (!(s.elevation_deg > 13.0)) day_bad++;
    }
    CHECK_EQ_INT(night_bad, 0);
    CHECK_EQ_INT(day_bad, 0);
    /* at the poles the elevation is ±δ all day */
    for (double h = 0; h <= 24; h += 3) {
        cu_solar n, s;
        CHECK(cu_solar_at(h, 90, 172, &n));
        CHECK(cu_solar_at(h, -90, 172, &s));
        CHECK_NEAR(n.elevation_deg, n.declination_deg, 1e-9);
        CHECK_NEAR(s.elevation_deg, -s.declination_deg, 1e-9);
        CHECK(s.direction[1] < 0 && isfinite(s.azimuth_deg));
    }
}

TEST(solar, first_and_last_day) {
    cu_solar a, b, c;
    CHECK(cu_solar_at(12, 0, 1, &a));
    CHECK(cu_solar_at(12, 0, 366, &b));
    CHECK(cu_solar_at(12, 0, 365, &c));
    CHECK_NEAR(a.declination_deg, -23.0, 0.15); /* January 1: −23.0° */
    CHECK_NEAR(b.declination_deg, a.declination_deg, 1e-9); /* day 366 continues into day 1 */
    CHECK(fabs(b.declination_deg - c.declination_deg) < 0.4);
    CHECK(cu_solar_at(0, 0, 1, &a) && cu_solar_at(24, 0, 366, &b));
}

TEST(solar, refuses_out_of_range) {
    cu_solar s = {0};
    s.elevation_deg = 7;
    CHECK(!cu_solar_at(-0.01, 0, 1, &s));
    CHECK(!cu_solar_at(24.01, 0, 1, &s));
    CHECK(!cu_solar_at(NAN, 0, 1, &s));
    CHECK(!cu_solar_at(12, 90.01, 1, &s));
    CHECK(!cu_solar_at(12, -90.01, 1, &s));
    CHECK(!cu_solar_at(12, INFINITY, 1, &s));
    CHECK(!cu_solar_at(12, 0, 0, &s));
    CHECK(!cu_solar_at(12, 0, 367, &s));
    CHECK(!cu_solar_at(12, 0, 1, NULL));
    CHECK_NEAR(s.elevation_deg, 7, 0); /* untouched */
}

TEST(solar, wrap_and_nearest_hours) {
    CHECK_NEAR(cu_solar_wrap_hours(23.75 + 0.25), 0.0, 0);
    CHECK_NEAR(cu_solar_wrap_hours(-0.25), 23.75, 1e-12);
    CHECK_NEAR(cu_solar_wrap_hours(9.5), 9.5, 0);
    /* the sun of 9:37 at 45 N on day 172 is found back to the minute */
    cu_solar s;
    CHECK(cu_solar_at(9.0 + 37 / 60.0, 45, 172, &s));
    CHECK_NEAR(cu_solar_nearest_hours(s.direction, 45, 172), 9.0 + 37 / 60.0, 1e-9);
    double west[3] = {-1, 0.3, 0}; /* a low western sun: the evening */
    double h = cu_solar_nearest_hours(west, 45, 172);
    CHECK(h > 16 && h < 21);
    CHECK_NEAR(cu_solar_nearest_hours((double[3]){0, 0, 0}, 45, 172), 12, 0);
}
