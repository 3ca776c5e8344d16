/* bench.h — `cumulus bench NAME`: benchmarks register with CU_BENCH from their own files.
 * A benchmark prints its figures and the machine (cu_bench_print_machine) and returns an exit
 * code; a missed target is reported, not an error (exit 0), unless --strict is given (exit 1). */
#ifndef CU_APP_BENCH_H
#define CU_APP_BENCH_H

#include <stdbool.h>
#include <stdio.h>

typedef int (*cu_bench_fn)(int argc, char **argv, bool strict);
void cu_bench_register(const char *name, const char *summary, cu_bench_fn fn);
void cu_bench_print_machine(void); /* CPU model, cores, OS: one line */
/* Helpers every bench shares: qsort order of doubles, the median of v[0..n) (sorts v; the mean
 * of the two middle values when n is even; NAN when n <= 0), sleeping s seconds of wall time. */
int cu_bench_cmp_double(const void *a, const void *b);
double cu_bench_median(double *v, int n);
void cu_bench_sleep(double s);
/* The error of views lit for a sun lagging the true one by 0.5, 1, 2, 4 and 8 degrees, as a
 * markdown table on out (app/bench_day.c; `cumulus bench day --error-table`, `cumulus report
 * --sun-lag`): 0, or -1 when a cloud cannot be lit. */
struct cu_scene;
int cu_day_lag_table(const struct cu_scene *sc, FILE *out);

#define CU_BENCH(ident, name, summary)                                                 \
    static int ident(int argc, char **argv, bool strict);                              \
    __attribute__((constructor)) static void ident##_register(void) {                 \
        cu_bench_register(name, summary, ident);                                       \
    }                                                                                  \
    static int ident(int argc, char **argv, bool strict)

#endif
