/* sun_api.c — the public API's time of day helpers (cumulus.h "clouds and sun from game code";
 * docs/time_of_day.md): cumulus_sun_at, NOAA's solar position from systems/solar. */
#include "cumulus/cumulus.h"
#include "solar/solar.h"

bool cumulus_sun_at(double hours, double latitude_deg, int day_of_year, double out_dir[3]) {
    cu_solar s;
    if (!out_dir || !cu_solar_at(hours, latitude_deg, day_of_year, &s)) return false;
    for (int i = 0; i < 3; i++) out_dir[i] = s.direction[i];
    return true;
}
