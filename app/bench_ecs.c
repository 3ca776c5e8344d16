/* bench_ecs.c — `cumulus bench ecs [--entities N] [--passes N] [--unaligned] [--pack]`, the ECS
 * iteration benchmark (docs/ecs.md "Figures"). 100k entities with a position and a velocity; one pass is a
 * system in the update phase doing position += velocity * dt over a two-component query, run
 * through cu_world_progress so the figure includes the scheduler, the skip check and the sync
 * point. Prints the median ms per pass over many passes and whether the <= 0.5 ms target is met.
 * --unaligned adds the velocities in reverse order (the worst case for sparse sets: no two rows
 * line up); --pack lets the system realign them (cu_query_pack) after its first pass. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/bench.h"
#include "app/cli.h"
#include "core/util.h"
#include "ecs/ecs.h"

typedef struct bvec3 { float x, y, z; } bvec3;

static void bench_move(cu_iter *it) {
    const float dt = (float)it->dt;
    while (cu_iter_next(it)) {
        bvec3 *p = cu_iter_column(it, 0);
        const bvec3 *v = cu_iter_column(it, 1);
        for (int i = 0; i < it->count; i++) {
            p[i].x += v[i].x * dt;
            p[i].y += v[i].y * dt;
            p[i].z += v[i].z * dt;
        }
    }
}

CU_BENCH(bench_ecs, "ecs", "iterate 100k entities with two components (target <= 0.5 ms per pass)") {
    int n = 100000, passes = 501;
    bool unaligned = false, pack = false;
    for (int i = 1; i < argc; i++) {
        int r = cu_flag_int(argc, argv, &i, "--entities", 1, 50000000, &n);
        if (r == 0) r = cu_flag_int(argc, argv, &i, "--passes", 1, 1000000, &passes);
        if (r == 0) r = cu_flag_bool(argv, &i, "--unaligned", &unaligned);
        if (r == 0) r = cu_flag_bool(argv, &i, "--pack", &pack);
        if (r < 0) return 2;
        if (r == 0 && strcmp(argv[i], "--strict") != 0) {
            cu_cli_error("bench", "ecs: %s: unknown flag (--entities N, --passes N, --unaligned, --pack, --strict)", argv[i]);
            return 2;
        }
    }
    cu_world *w = cu_world_make(&(cu_world_desc){.entity_capacity = n});
    double *ms = malloc((size_t)passes * sizeof *ms);
    if (!w || !ms) {
        fprintf(stderr, "cumulus bench: ecs: out of memory\n");
        cu_world_destroy(w);
        free(ms);
        return 3;
    }
    cu_component P = cu_component_register(w, &(cu_component_desc){.name = "position", .size = sizeof(bvec3)});
    cu_component V = cu_component_register(w, &(cu_component_desc){.name = "velocity", .size = sizeof(bvec3)});
    cu_entity *es = malloc((size_t)n * sizeof *es);
    if (!es) {
        fprintf(stderr, "cumulus bench: ecs: out of memory\n");
        cu_world_destroy(w);
        free(ms);
        return 3;
    }
    for (int i = 0; i < n; i++) {
        es[i] = cu_entity_create(w);
        cu_set(w, es[i], P, &(bvec3){0, 0, 0});
        /* --unaligned: velocities added in reverse order, so no two rows line up and every
         * entity costs a sparse lookup (the worst case of sparse-set iteration). */
        if (!unaligned) cu_set(w, es[i], V, &(bvec3){1, 2, (float)(i % 7)});
    }
    for (int i = n - 1; unaligned && i >= 0; i--) cu_set(w, es[i], V, &(bvec3){1, 2, (float)(i % 7)});
    free(es);
    cu_system_register(w, &(cu_system_desc){.name = "move", .phase = CU_ON_UPDATE, .query = {.with = {P, V}}, .fn = bench_move, .pack = pack});
    const double dt = 1.0 / 64.0; /* exact in binary: the check below is exact */
    for (int k = 0; k < 20; k++) cu_world_progress(w, dt); /* warm caches */
    for (int k = 0; k < passes; k++) {
        double t0 = cu_wall_seconds();
        cu_world_progress(w, dt);
        ms[k] = (cu_wall_seconds() - t0) * 1e3;
    }
    /* The passes did the work: every position moved by (20 + passes) steps. */
    int total = 20 + passes, wrong = 0;
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {P, V}});
    int seen = 0;
    while (cu_iter_next(&it)) {
        const bvec3 *p = cu_iter_column(&it, 0);
        for (int i = 0; i < it.count; i++, seen++) {
            float want = (float)total * (float)dt * 2.0f;
            if (p[i].y < want * 0.999f || p[i].y > want * 1.001f) wrong++;
        }
    }
    qsort(ms, (size_t)passes, sizeof *ms, cu_bench_cmp_double);
    double med = ms[passes / 2], lo = ms[0], p90 = ms[(int)(passes * 0.9)];
    cu_bench_print_machine();
    printf("ecs: %d entities, 2 components (position += velocity * dt), %d passes through cu_world_progress%s\n", n, passes,
           unaligned ? (pack ? ", rows unaligned, system packs them" : ", rows unaligned") : "");
    printf("ecs: median %.3f ms per pass (min %.3f, p90 %.3f); %.2f ns per entity\n", med, lo, p90, med * 1e6 / n);
    bool met = med <= 0.5;
    if (n == 100000) printf("ecs: target <= 0.5 ms per pass for 100k entities: %s\n", met ? "met" : "MISSED");
    else printf("ecs: target applies to 100k entities (ran %d): not judged\n", n), met = true;
    cu_world_destroy(w);
    free(ms);
    if (wrong || seen != n) {
        fprintf(stderr, "cumulus bench: ecs: %d of %d positions wrong after the passes\n", wrong, seen);
        return 1;
    }
    return (strict && !met) ? 1 : 0;
}
