/* solar.c — the sun's direction from the time of day, latitude and day of the year.
 *
 * NOAA Global Monitoring Division, "General Solar Position Calculations" (Spencer 1971):
 *   γ     = 2π/365 · (day − 1 + (hour − 12)/24)
 *   EoT   = 229.18 · (0.000075 + 0.001868 cos γ − 0.032077 sin γ − 0.014615 cos 2γ − 0.040849 sin 2γ)  [min]
 *   δ     = 0.006918 − 0.399912 cos γ + 0.070257 sin γ − 0.006758 cos 2γ + 0.000907 sin 2γ
 *           − 0.002697 cos 3γ + 0.00148 sin 3γ                                                      [rad]
 *   true solar time (min) = 60·hour + EoT;  hour angle h = tst/4 − 180°
 * The direction is written in east/north/up from δ, h and the latitude φ without an azimuth, so the
 * poles and the zenith need no special case:
 *   east = −cos δ sin h,  north = cos φ sin δ − sin φ cos δ cos h,  up = sin φ sin δ + cos φ cos δ cos h
 * and mapped to the world (docs/contract.md §1.1): x = east, y = up, z = −north.
 * NOAA uses 366 for leap years in γ; one year length (365) is used here, so day 366 continues day 365
 * smoothly into the next year's day 1 (δ and EoT change by less than 0.4° and 0.5 min a day).
 */
#include <math.h>

#include "solar/solar.h"

static const double PI = 3.14159265358979323846;

double cu_solar_fractional_year(int day_of_year, double hours) {
    return 2.0 * PI / 365.0 * ((double)(day_of_year - 1) + (hours - 12.0) / 24.0);
}

double cu_solar_declination(double g) {
    return 0.006918 - 0.399912 * cos(g) + 0.070257 * sin(g) - 0.006758 * cos(2 * g) + 0.000907 * sin(2 * g) -
           0.002697 * cos(3 * g) + 0.00148 * sin(3 * g);
}

double cu_solar_equation_of_time(double g) {
    return 229.18 * (0.000075 + 0.001868 * cos(g) - 0.032077 * sin(g) - 0.014615 * cos(2 * g) -
                     0.040849 * sin(2 * g));
}

bool cu_solar_at(double hours, double latitude_deg, int day_of_year, cu_solar *out) {
    if (!out || !isfinite(hours) || !isfinite(latitude_deg)) return false;
    if (!(hours >= 0.0 && hours <= CU_SOLAR_MAX_HOURS)) return false;
    if (!(latitude_deg >= -90.0 && latitude_deg <= 90.0)) return false;
    if (day_of_year < 1 || day_of_year > CU_SOLAR_MAX_DAY) return false;
    double g = cu_solar_fractional_year(day_of_year, hours);
    double decl = cu_solar_declination(g);
    double eot = cu_solar_equation_of_time(g);
    double tst = 60.0 * hours + eot;
    double h_deg = tst / 4.0 - 180.0;
    double h = h_deg * PI / 180.0, phi = latitude_deg * PI / 180.0;
    double east = -cos(decl) * sin(h);
    double north = cos(phi) * sin(decl) - sin(phi) * cos(decl) * cos(h);
    double up = sin(phi) * sin(decl) + cos(phi) * cos(decl) * cos(h);
    double len = sqrt(east * east + north * north + up * up); /* 1 up to rounding */
    east /= len, north /= len, up /= len;
    if (up > 1.0) up = 1.0;
    if (up < -1.0) up = -1.0;
    double az = 0.0;
    if (fabs(east) > 1e-15 || fabs(north) > 1e-15) {
        az = atan2(east, north) * 180.0 / PI;
        if (az < 0.0) az += 360.0;
        if (az >= 360.0) az -= 360.0;
    }
    out->declination_deg = decl * 180.0 / PI;
    out->equation_min = eot;
    out->hour_angle_deg = h_deg;
    out->elevation_deg = asin(up) * 180.0 / PI;
    out->azimuth_deg = az;
    out->direction[0] = east;
    out->direction[1] = up;
    out->direction[2] = -north;
    return true;
}

double cu_solar_wrap_hours(double hours) {
    if (!isfinite(hours)) return 12.0;
    double h = fmod(hours, 24.0);
    if (h < 0) h += 24.0;
    return h >= 24.0 ? 0.0 : h;
}

double cu_solar_nearest_hours(const double direction[3], double latitude_deg, int day_of_year) {
    double best = 12.0, best_dot = -2.0;
    double l = direction ? sqrt(direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2]) : 0;
    if (!(l > 0) || !isfinite(l)) return best;
    for (int m = 0; m < 24 * 60; m++) {
        cu_solar s;
        if (!cu_solar_at(m / 60.0, latitude_deg, day_of_year, &s)) return 12.0;
        double d = (s.direction[0] * direction[0] + s.direction[1] * direction[1] + s.direction[2] * direction[2]) / l;
        if (d > best_dot) best_dot = d, best = m / 60.0;
    }
    return best;
}
