# Solar position (docs/time_of_day.md "Solar position"): the sun's direction from the time of day,
# latitude and day of the year (NOAA / Spencer). Knows no cloud; the scene's sun.time uses it.
add_library(cu_solar STATIC systems/solar/solar.c)
cu_module_include(cu_solar systems/solar)
target_link_libraries(cu_solar PUBLIC m)
cu_add_test(test_solar SOURCES tests/unit/test_solar.c LIBS cu_solar)
