/* bench_blend.c — `cumulus bench blend`: CPU time per frame of the run-time blend system
 * (view selection, blend weights, under layer, billboard frame; docs/contract.md §5) for 10, 1 000, 10 000
 * and 100 000 clouds on one core. Target (docs/runtime_systems.md): ≤ 1 ms per frame at 10 000 clouds.
 *
 * Why this shape: a frame runs cu_blend_compute_batch once over every cloud, so that is what is
 * timed, on inputs spread like a real sky (clouds over ±20 km; the camera moves between samples).
 * A sample is max(1, 10000/n) frames, so the clock's own cost does not swamp small n; samples
 * are taken until about --seconds (default 0.2) have passed. Columns: median and best wall time
 * per frame, median thread CPU time per frame (cpu_ms: the "CPU time per frame", which
 * preemption on a shared machine does not inflate), and the same clouds run as entities through
 * the ECS system of blend_system.h (ecs_cpu_ms: one cu_world_progress per frame with only that
 * system registered). The target is judged on cpu_ms and ecs_cpu_ms.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/bench.h"
#include "app/cli.h"
#include "cloud_blend/blend.h"
#include "cloud_blend/blend_system.h"
#include "core/rng.h"
#include "core/util.h"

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
    printf("%8s %10s %10s %10s %10s %8s %11s\n", "clouds", "median_ms", "best_ms", "cpu_ms", "ns/cloud", "frames",
           "ecs_cpu_ms");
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
            /* What a per-frame system does: eb is per cloud, cached once. */
            in[i].bake_elevation = cu_blend_bake_elevation(in[i].center.y, 0.0, 3000);
        }
        enum { MAX_SAMPLES = 100000 };
        const int reps = n < 10000 ? 10000 / n : 1;
        double *times = malloc(sizeof(double) * MAX_SAMPLES), *cpu = malloc(sizeof(double) * MAX_SAMPLES);
        int samples = 0;
        double start = cu_wall_seconds();
        while (samples < MAX_SAMPLES && (samples < 5 || cu_wall_seconds() - start < min_time)) {
            cu_v3 eye = cu_v3_make(-3000 + samples * 0.37, 50, samples * 0.11);
            cu_v3 fwd = cu_v3_make(1, 0.3, 0.001 * (samples % 7));
            for (int i = 0; i < n; i++) in[i].eye = eye, in[i].view_dir = fwd;
            double t0 = cu_wall_seconds(), c0 = cu_thread_cpu_seconds();
            for (int f = 0; f < reps; f++) cu_blend_compute_batch(in, n, out);
            cpu[samples] = (cu_thread_cpu_seconds() - c0) / reps;
            times[samples++] = (cu_wall_seconds() - t0) / reps;
            sink += out[samples % n].weight[0];
        }
        qsort(times, (size_t)samples, sizeof *times, cu_bench_cmp_double);
        qsort(cpu, (size_t)samples, sizeof *cpu, cu_bench_cmp_double);
        double med = times[samples / 2], best = times[0], cpu_med = cpu[samples / 2];
        /* The same clouds through the ECS system. */
        double ecs_med = -1;
        cu_world *w = cu_world_make(&(cu_world_desc){.entity_capacity = n + 16});
        static cu_cloud_blend_module m;
        memset(&m, 0, sizeof m);
        if (w && cu_cloud_blend_import(w, &m)) {
            for (int i = 0; i < n; i++) {
                cu_blend_cloud c = {in[i].center,        in[i].radius,     in[i].views,     in[i].blend,
                                    in[i].under,         in[i].view_distance, in[i].ring_eye_y, in[i].ring_phi0,
                                    in[i].bake_elevation};
                cu_blend_attach(w, &m, cu_entity_create(w), &c);
            }
            int es = 0;
            start = cu_wall_seconds();
            while (es < MAX_SAMPLES && (es < 5 || cu_wall_seconds() - start < min_time)) {
                m.observer.eye = cu_v3_make(-3000 + es * 0.37, 50, es * 0.11);
                m.observer.view_dir = cu_v3_make(1, 0.3, 0.001 * (es % 7));
                double c0 = cu_thread_cpu_seconds();
                for (int f = 0; f < reps; f++) cu_world_progress(w, 1.0 / 60);
                cpu[es++] = (cu_thread_cpu_seconds() - c0) / reps;
            }
            qsort(cpu, (size_t)es, sizeof *cpu, cu_bench_cmp_double);
            ecs_med = cpu[es / 2];
        }
        if (w) cu_world_destroy(w);
        printf("%8d %10.4f %10.4f %10.4f %10.1f %8d %11.4f\n", n, med * 1e3, best * 1e3, cpu_med * 1e3,
               cpu_med / n * 1e9, samples * reps, ecs_med * 1e3);
        if (n == 10000 && (cpu_med > 1e-3 || ecs_med > 1e-3)) ok = false;
        free(times);
        free(cpu);
        free(in);
        free(out);
    }
    printf("target: <= 1 ms CPU per frame at 10000 clouds (cpu_ms and ecs_cpu_ms): %s (checksum %.3f)\n",
           ok ? "met" : "MISSED", sink);
    return (!ok && strict) ? 1 : 0;
}
