/* bench_blend.c — `cumulus bench blend`: CPU time per frame of the run-time blend system
 * (view selection, blend weights, under layer, billboard frame; SPEC §5) for 10, 1 000, 10 000
 * and 100 000 clouds on one core. Target (issue 6): ≤ 1 ms per frame at 10 000 clouds.
 *
 * Why this shape: a frame runs cu_blend_compute_batch once over every cloud, so that is what is
 * timed, on inputs spread like a real sky (clouds over ±20 km, the camera moving a little each
 * frame so nothing is constant-folded). Each size is repeated until about 0.2 s has passed; the
 * figure is the median frame time, with the best beside it (timings on a shared machine are
 * noisy: compare medians).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/bench.h"
#include "app/cli.h"
#include "cloud_blend/blend.h"
#include "core/rng.h"
#include "core/util.h"

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

CU_BENCH(bench_blend, "blend", "CPU blend + billboard system for 10 .. 100000 clouds (target <= 1 ms at 10000)") {
    double min_time = 0.2;
    int under = CU_UNDER_PAPER;
    for (int i = 1; i < argc; i++) {
        int r;
        if ((r = cu_flag_double(argc, argv, &i, "--seconds", 0.001, 60, &min_time))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if (!strcmp(argv[i], "--calibrated")) {
            under = CU_UNDER_CALIBRATED;
            continue;
        }
        if (!strcmp(argv[i], "--strict")) continue;
        cu_cli_error("bench blend", "%s: unknown flag (--seconds S, --calibrated, --strict)", argv[i]);
        return CU_EXIT_INPUT;
    }
    cu_bench_print_machine();
    printf("blend: one thread, mode paper, under %s\n", under == CU_UNDER_CALIBRATED ? "calibrated" : "paper");
    printf("%8s %12s %12s %10s %8s\n", "clouds", "median_ms", "best_ms", "ns/cloud", "frames");
    static const int sizes[] = {10, 1000, 10000, 100000};
    bool ok = true;
    double sink = 0;
    for (int k = 0; k < 4; k++) {
        int n = sizes[k];
        cu_blend_input *in = malloc(sizeof *in * (size_t)n);
        cu_blend_result *out = malloc(sizeof *out * (size_t)n);
        if (!in || !out) {
            free(in), free(out);
            fprintf(stderr, "bench blend: out of memory\n");
            return CU_EXIT_IO;
        }
        cu_rng r = cu_rng_seed(99, (uint64_t)n);
        for (int i = 0; i < n; i++) {
            memset(&in[i], 0, sizeof in[i]);
            in[i].center = cu_v3_make(40000 * cu_rng_f64(&r) - 20000, 800 + 2000 * cu_rng_f64(&r),
                                      40000 * cu_rng_f64(&r) - 20000);
            in[i].radius = 200 + 400 * cu_rng_f64(&r);
            in[i].views = 32;
            in[i].under = under;
            in[i].view_distance = 3000;
        }
        enum { MAX_FRAMES = 100000 };
        double *times = malloc(sizeof(double) * MAX_FRAMES);
        int frames = 0;
        double start = cu_now();
        while (frames < MAX_FRAMES && (frames < 5 || cu_now() - start < min_time)) {
            cu_v3 eye = cu_v3_make(-3000 + frames * 0.37, 50, frames * 0.11);
            cu_v3 fwd = cu_v3_make(1, 0.3, 0.001 * (frames % 7));
            for (int i = 0; i < n; i++) in[i].eye = eye, in[i].view_dir = fwd;
            double t0 = cu_now();
            cu_blend_compute_batch(in, n, out);
            times[frames++] = cu_now() - t0;
            sink += out[frames % n].weight[0];
        }
        qsort(times, (size_t)frames, sizeof *times, cmp_double);
        double med = times[frames / 2], best = times[0];
        printf("%8d %12.4f %12.4f %10.1f %8d\n", n, med * 1e3, best * 1e3, med / n * 1e9, frames);
        if (n == 10000 && med > 1e-3) ok = false;
        free(times);
        free(in);
        free(out);
    }
    printf("target: <= 1 ms per frame at 10000 clouds: %s (checksum %.3f)\n", ok ? "met" : "MISSED", sink);
    return (!ok && strict) ? 1 : 0;
}
