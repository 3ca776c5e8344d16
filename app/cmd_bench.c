/* cmd_bench.c — `cumulus bench NAME [--strict] [ARGS]`: runs a registered benchmark. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/utsname.h>
#include <time.h>

#include "app/bench.h"
#include "app/cli.h"
#include "core/util.h"

typedef struct bench { const char *name, *summary; cu_bench_fn fn; } bench;
static bench g_benches[32];
static int g_nbench;

void cu_bench_register(const char *name, const char *summary, cu_bench_fn fn) {
    if (g_nbench < 32) g_benches[g_nbench++] = (bench){name, summary, fn};
}

int cu_bench_cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

double cu_bench_median(double *v, int n) {
    if (n <= 0) return NAN;
    qsort(v, (size_t)n, sizeof *v, cu_bench_cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void cu_bench_sleep(double s) {
    if (!(s > 0)) return;
    struct timespec ts = {(time_t)s, (long)((s - floor(s)) * 1e9)};
    nanosleep(&ts, NULL);
}

void cu_bench_print_machine(void) {
    char model[256] = "unknown CPU";
    FILE *f = fopen("/proc/cpuinfo", "r");
    if (f) {
        char line[512];
        while (fgets(line, sizeof line, f)) {
            if (!strncmp(line, "model name", 10)) {
                char *c = strchr(line, ':');
                if (c) {
                    snprintf(model, sizeof model, "%s", c + 2);
                    model[strcspn(model, "\n")] = 0;
                }
                break;
            }
        }
        fclose(f);
    }
    struct utsname u;
    uname(&u);
    printf("machine: %s, %d cores, %s %s %s\n", model, cu_cpu_count(), u.sysname, u.release, u.machine);
}

CU_COMMAND(cmd_bench, "bench", "NAME [--strict] [ARGS...]   (NAME: list to see them)", "run a benchmark") {
    if (argc < 2 || !strcmp(argv[1], "list")) {
        for (int i = 0; i < g_nbench; i++) printf("%-10s %s\n", g_benches[i].name, g_benches[i].summary);
        return argc < 2 ? 2 : 0;
    }
    bool strict = false;
    for (int i = 2; i < argc; i++)
        if (!strcmp(argv[i], "--strict")) strict = true;
    for (int i = 0; i < g_nbench; i++)
        if (!strcmp(g_benches[i].name, argv[1])) return g_benches[i].fn(argc - 1, argv + 1, strict);
    cu_cli_error("bench", "%s: unknown benchmark ('cumulus bench list' shows them)", argv[1]);
    return 2;
}
