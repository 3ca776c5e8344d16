/* solar.h — where the sun is at a time of day (docs/time_of_day.md "Solar position").
 *
 * NOAA's "General Solar Position Calculations" (NOAA Global Monitoring Division), which uses
 * Spencer's (1971) Fourier series for the declination and the equation of time. The world is
 * docs/contract.md §1.1: y up, right-handed, with +x east and −z north (so +z is south).
 */
#ifndef CU_SOLAR_H
#define CU_SOLAR_H

#include <stdbool.h>

/* The ranges the helper accepts (inclusive). */
#define CU_SOLAR_MAX_HOURS 24.0
#define CU_SOLAR_MAX_DAY 366

typedef struct cu_solar {
    double declination_deg;   /* δ */
    double equation_min;      /* equation of time: true solar time − mean solar time, minutes */
    double hour_angle_deg;    /* h: 0 at true solar noon, positive in the afternoon */
    double elevation_deg;     /* above the horizon (negative at night), no refraction */
    double azimuth_deg;       /* clockwise from north, [0, 360); 0 when the sun is at the zenith or nadir */
    double direction[3];      /* unit vector toward the sun in the world frame (y < 0 at night) */
} cu_solar;

/* The fractional year γ (radians) of NOAA's formulas for a day (1 … 366) and mean solar hour. */
double cu_solar_fractional_year(int day_of_year, double hours);
/* Spencer's declination δ (radians) and equation of time (minutes) at the fractional year γ. */
double cu_solar_declination(double gamma);
double cu_solar_equation_of_time(double gamma);

/* The sun at `hours` of local mean solar time (0 … 24: the clock time of an observer on the
 * central meridian of its time zone; elsewhere add (longitude − 15°·zone)/15° h), at latitude
 * −90 … 90 degrees (north positive) on day 1 … 366 of the year. False (and *out untouched) when an
 * argument is out of range or not finite. */
bool cu_solar_at(double hours, double latitude_deg, int day_of_year, cu_solar *out);

/* Stepping the time of day (the view's and the editor's keys): hours + delta wrapped into [0, 24). */
double cu_solar_wrap_hours(double hours);
/* The time of day (to the minute, 0 … 23:59) at which the sun at that latitude and day comes
 * nearest to `direction` (toward the sun; need not be unit): where a time-of-day control starts
 * when a scene gives only a direction. 12 when direction is zero or an argument is out of range. */
double cu_solar_nearest_hours(const double direction[3], double latitude_deg, int day_of_year);

#endif
