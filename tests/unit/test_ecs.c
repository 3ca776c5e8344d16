/* test_ecs.c — the ECS world (engine/ecs/ecs.c): handles and generations, a million entities,
 * multi-component queries and their runs, phase order, deferred commands, change notification,
 * system skipping and reflection-driven access to component fields. Each test owns its world. */
#include "tests/test.h"

#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "ecs/ecs.h"

typedef struct vec3 { double x, y, z; } vec3;

static const cu_field vec3_fields[] = {
    CU_FIELD_NUM(vec3, "x", CU_F_F64, x, 1, 1, -100, 100, "m", 0, NULL),
    CU_FIELD_NUM(vec3, "y", CU_F_F64, y, 1, 2, 1, 0, NULL, 0, NULL),
    CU_FIELD_NUM(vec3, "z", CU_F_F64, z, 1, 3, 1, 0, NULL, 0, NULL),
};
static CU_TYPE(vec3_type, vec3, "vec3", vec3_fields);

TEST(ecs, handle_generations_and_reuse) {
    cu_world *w = cu_world_make(NULL);
    CHECK(!cu_entity_alive(w, (cu_entity){0}));
    cu_entity a = cu_entity_create(w);
    CHECK(a.id != 0);
    CHECK(cu_entity_alive(w, a));
    CHECK_EQ_INT(cu_entity_generation(a), 1);
    cu_component c = cu_component_register(w, &(cu_component_desc){.name = "v", .size = sizeof(vec3)});
    CHECK(cu_set(w, a, c, &(vec3){1, 2, 3}));
    CHECK(cu_entity_destroy(w, a));
    CHECK(!cu_entity_alive(w, a));
    CHECK(!cu_entity_destroy(w, a)); /* twice: refused */
    cu_entity b = cu_entity_create(w);
    CHECK_EQ_INT(cu_entity_index(b), cu_entity_index(a)); /* slot reused ... */
    CHECK_EQ_INT(cu_entity_generation(b), 2);             /* ... under a new generation */
    CHECK(!cu_entity_eq(a, b));
    CHECK(!cu_entity_alive(w, a));
    CHECK(cu_get(w, a, c) == NULL); /* a stale handle reaches nothing */
    CHECK(!cu_has(w, b, c));        /* and the new entity did not inherit a's component */
    cu_test_capture_begin();
    CHECK(!cu_set(w, a, c, &(vec3){0}));
    cu_test_capture_end();
    CHECK(strstr(cu_test_capture_text(), "ECS: set 'v' on an entity that is not alive") != NULL);
    /* A forged handle for a free slot's next generation is not alive either. */
    cu_entity_destroy(w, b);
    cu_entity forged = {((uint64_t)3 << 32) | cu_entity_index(b)};
    CHECK(!cu_entity_alive(w, forged));
    CHECK_EQ_INT(cu_entity_count(w), 0);
    cu_world_destroy(w);
}

TEST(ecs, one_million_entities) {
    enum { N = 1000000 };
    cu_world *w = cu_world_make(&(cu_world_desc){.entity_capacity = 16});
    cu_component tag = cu_component_register(w, &(cu_component_desc){.name = "tag"});
    cu_entity *es = malloc(N * sizeof *es);
    double t0 = cu_wall_seconds();
    for (int i = 0; i < N; i++) {
        es[i] = cu_entity_create(w);
        if (i % 2 == 0) cu_set(w, es[i], tag, NULL);
    }
    double t1 = cu_wall_seconds();
    CHECK_EQ_INT(cu_entity_count(w), N);
    CHECK_EQ_INT(cu_component_count(w, tag), N / 2);
    int bad = 0;
    for (int i = 0; i < N; i++) bad += !cu_entity_alive(w, es[i]) || cu_entity_index(es[i]) != (uint32_t)i;
    CHECK_EQ_INT(bad, 0);
    for (int i = 0; i < N; i++) cu_entity_destroy(w, es[i]);
    double t2 = cu_wall_seconds();
    CHECK_EQ_INT(cu_entity_count(w), 0);
    CHECK_EQ_INT(cu_component_count(w, tag), 0);
    /* Recreate: every slot is reused, no new handle equals an old one. */
    int clash = 0, alive_old = 0;
    for (int i = 0; i < N; i++) {
        cu_entity e = cu_entity_create(w);
        clash += cu_entity_generation(e) != 2;
    }
    for (int i = 0; i < N; i++) alive_old += cu_entity_alive(w, es[i]);
    CHECK_EQ_INT(clash, 0);
    CHECK_EQ_INT(alive_old, 0);
    CHECK_EQ_INT(cu_entity_count(w), N);
    printf("  1e6 entities: create+tag half %.1f ms, destroy %.1f ms\n", (t1 - t0) * 1e3, (t2 - t1) * 1e3);
    free(es);
    cu_world_destroy(w);
}

TEST(ecs, multi_component_queries) {
    cu_world *w = cu_world_make(NULL);
    cu_component A = cu_component_register(w, &(cu_component_desc){.name = "A", .size = sizeof(int)});
    cu_component B = cu_component_register(w, &(cu_component_desc){.name = "B", .size = sizeof(double)});
    cu_component C = cu_component_register(w, &(cu_component_desc){.name = "C"}); /* tag */
    enum { N = 1000 };
    cu_entity es[N];
    int expect_ab = 0, expect_ab_not_c = 0;
    for (int i = 0; i < N; i++) {
        es[i] = cu_entity_create(w);
        if (i % 2 == 0) cu_set(w, es[i], A, &i);
        if (i % 3 == 0) cu_set(w, es[i], B, &(double){i * 0.5});
        if (i % 5 == 0) cu_set(w, es[i], C, NULL);
        expect_ab += i % 6 == 0;
        expect_ab_not_c += i % 6 == 0 && i % 5 != 0;
    }
    CHECK_EQ_INT(cu_query_count(w, &(cu_query_desc){.with = {A, B}}), expect_ab);
    CHECK_EQ_INT(cu_query_count(w, &(cu_query_desc){.with = {B, A}}), expect_ab);
    CHECK_EQ_INT(cu_query_count(w, &(cu_query_desc){.with = {A, B}, .without = {C}}), expect_ab_not_c);
    CHECK_EQ_INT(cu_query_count(w, &(cu_query_desc){.with = {A, B, C}}), N / 30 + 1);
    CHECK_EQ_INT(cu_query_count(w, &(cu_query_desc){0}), 0);
    /* Every yielded entity has both, and the columns hold its own values. */
    int seen = 0, wrong = 0;
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {B, A}});
    while (cu_iter_next(&it)) {
        double *b = cu_iter_column(&it, 0);
        int *a = cu_iter_column(&it, 1);
        for (int i = 0; i < it.count; i++) {
            int k = (int)cu_entity_index(it.entities[i]);
            wrong += a[i] != k || b[i] != k * 0.5 || k % 6 != 0;
            wrong += cu_get(w, it.entities[i], A) != &a[i];
            seen++;
        }
    }
    CHECK_EQ_INT(seen, expect_ab);
    CHECK_EQ_INT(wrong, 0);
    /* Components added in the same order line up: one run covers them all. */
    cu_component P = cu_component_register(w, &(cu_component_desc){.name = "P", .size = sizeof(vec3)});
    cu_component V = cu_component_register(w, &(cu_component_desc){.name = "V", .size = sizeof(vec3)});
    for (int i = 0; i < 100; i++) {
        cu_entity e = cu_entity_create(w);
        cu_set(w, e, P, &(vec3){i, 0, 0});
        cu_set(w, e, V, &(vec3){1, 0, 0});
    }
    int runs = 0, total = 0;
    it = cu_query_iter(w, &(cu_query_desc){.with = {P, V}});
    while (cu_iter_next(&it)) runs++, total += it.count;
    CHECK_EQ_INT(runs, 1);
    CHECK_EQ_INT(total, 100);
    cu_world_destroy(w);
}

static char g_order[64];
static void sys_record(cu_iter *it) {
    size_t n = strlen(g_order);
    g_order[n] = *(const char *)it->user;
    g_order[n + 1] = 0;
}

TEST(ecs, phase_order) {
    cu_world *w = cu_world_make(NULL);
    /* Registered out of phase order; expected: phase, then registration. */
    static const char names[] = "abcdefghi";
    cu_system_phase ph[] = {CU_ON_RENDER, CU_ON_LOAD, CU_ON_VALIDATE, CU_ON_UPDATE, CU_ON_LOAD,
                            CU_ON_BLEND, CU_ON_PRE_RENDER, CU_ON_BAKE_DISPATCH, CU_ON_UPDATE};
    for (int i = 0; i < 9; i++)
        cu_system_register(w, &(cu_system_desc){.name = (char[]){names[i], 0}, .phase = ph[i], .fn = sys_record, .user = (void *)&names[i]});
    g_order[0] = 0;
    cu_world_progress(w, 0.016);
    CHECK_STR(g_order, "bedihfgac");
    g_order[0] = 0;
    cu_world_progress(w, 0.016);
    CHECK_STR(g_order, "bedihfgac"); /* the same every frame */
    CHECK_EQ_INT(cu_world_frame(w), 2);
    CHECK_STR(cu_system_phase_name(CU_ON_BAKE_DISPATCH), "bake_dispatch");
    CHECK(cu_system_lookup(w, "h").id == 8);
    cu_world_destroy(w);
}

typedef struct defer_ctx { cu_component A, B; cu_entity spawned; int seen_b; } defer_ctx;

static void sys_spawn(cu_iter *it) {
    defer_ctx *c = it->user;
    while (cu_iter_next(it)) {
        for (int i = 0; i < it->count; i++) {
            /* structural changes while iterating A: queued */
            cu_set(it->world, it->entities[i], c->B, &(double){7});
            c->spawned = cu_entity_create(it->world);
            cu_set(it->world, c->spawned, c->A, &(int){99});
            CHECK(!cu_has(it->world, it->entities[i], c->B));
        }
    }
}
static void sys_count_b(cu_iter *it) {
    defer_ctx *c = it->user;
    while (cu_iter_next(it)) c->seen_b += it->count;
}

TEST(ecs, deferred_commands) {
    cu_world *w = cu_world_make(NULL);
    cu_component A = cu_component_register(w, &(cu_component_desc){.name = "A", .size = sizeof(int)});
    cu_component B = cu_component_register(w, &(cu_component_desc){.name = "B", .size = sizeof(double)});
    enum { N = 50 };
    cu_entity es[N];
    for (int i = 0; i < N; i++) {
        es[i] = cu_entity_create(w);
        cu_set(w, es[i], A, &i);
    }
    /* Destroy and add while iterating, inside an explicit defer scope. */
    uint64_t applied0 = cu_world_commands_applied(w);
    cu_defer_begin(w);
    CHECK(cu_is_deferred(w));
    cu_entity made = cu_entity_create(w);
    CHECK(cu_entity_alive(w, made)); /* handle reserved at once */
    int visited = 0;
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {A}});
    while (cu_iter_next(&it)) {
        for (int i = 0; i < it.count; i++) {
            visited++;
            int v = ((int *)cu_iter_column(&it, 0))[i];
            if (v % 2) CHECK(cu_entity_destroy(w, it.entities[i]));
            else CHECK(cu_set(w, it.entities[i], B, &(double){v}));
            CHECK(cu_set(w, made, A, &(int){1000 + visited})); /* last write wins */
        }
    }
    CHECK_EQ_INT(visited, N);          /* iteration undisturbed */
    CHECK_EQ_INT(cu_entity_count(w), N + 1);
    CHECK_EQ_INT(cu_component_count(w, B), 0);
    CHECK(!cu_has(w, made, A));
    CHECK(cu_remove(w, es[0], A));     /* queued too */
    CHECK(cu_has(w, es[0], A));
    cu_entity late = cu_entity_create(w);
    CHECK(cu_set(w, late, B, &(double){1}));
    CHECK(cu_remove(w, late, B));      /* removes what the set before it adds */
    cu_defer_begin(w); /* nested: the outer end is the sync point */
    cu_defer_end(w);
    CHECK_EQ_INT(cu_component_count(w, B), 0);
    cu_defer_end(w);
    CHECK(!cu_is_deferred(w));
    CHECK_EQ_INT(cu_entity_count(w), N / 2 + 2);
    CHECK_EQ_INT(cu_component_count(w, B), N / 2);
    CHECK(!cu_has(w, late, B));
    CHECK(!cu_has(w, es[0], A));
    CHECK(cu_has(w, es[0], B));
    CHECK(!cu_entity_alive(w, es[1]));
    CHECK_EQ_INT(*(int *)cu_get(w, made, A), 1000 + N);
    CHECK_EQ_INT(cu_world_commands_applied(w) - applied0, N + N + 3); /* N/2 destroys, N/2 sets, N sets, 1 remove, late's set and remove */

    /* Systems: commands of a phase are applied at its end, visible to later phases. */
    defer_ctx c = {A, B, {0}, 0};
    cu_component T = cu_component_register(w, &(cu_component_desc){.name = "T"});
    cu_entity trigger = cu_entity_create(w);
    cu_set(w, trigger, T, NULL);
    int b_before = cu_component_count(w, B);
    cu_system_register(w, &(cu_system_desc){.name = "spawn", .phase = CU_ON_UPDATE, .query = {.with = {T}}, .fn = sys_spawn, .user = &c});
    cu_system_register(w, &(cu_system_desc){.name = "late", .phase = CU_ON_RENDER, .query = {.with = {B}}, .fn = sys_count_b, .user = &c});
    cu_world_progress(w, 0.1);
    CHECK_EQ_INT(c.seen_b, b_before + 1); /* render saw the B set during update */
    CHECK_EQ_INT(*(int *)cu_get(w, c.spawned, A), 99);
    cu_world_destroy(w);
}

typedef struct ev_log { int added, set, changed, removed; double removed_value; char seq[64]; } ev_log;

static void on_event(cu_world *w, cu_entity e, cu_component c, uint32_t event, const void *value, void *user) {
    (void)w, (void)e, (void)c;
    ev_log *l = user;
    char ch = '?';
    if (event == CU_EVENT_ADDED) l->added++, ch = 'a';
    if (event == CU_EVENT_SET) l->set++, ch = 's';
    if (event == CU_EVENT_CHANGED) l->changed++, ch = 'c';
    if (event == CU_EVENT_REMOVED) l->removed++, ch = 'r', l->removed_value = ((const vec3 *)value)->x;
    size_t n = strlen(l->seq);
    if (n + 1 < sizeof l->seq) l->seq[n] = ch, l->seq[n + 1] = 0;
}

TEST(ecs, change_notifications) {
    cu_world *w = cu_world_make(NULL);
    cu_component P = cu_component_register(w, &(cu_component_desc){.name = "P", .size = sizeof(vec3), .type = &vec3_type, .track_changes = true});
    ev_log all = {0}, removed_only = {0};
    cu_observer o = cu_observer_register(w, &(cu_observer_desc){.component = P, .fn = on_event, .user = &all});
    cu_observer_register(w, &(cu_observer_desc){.component = P, .events = CU_EVENT_REMOVED, .fn = on_event, .user = &removed_only});
    cu_entity e = cu_entity_create(w), f = cu_entity_create(w), g = cu_entity_create(w);
    cu_set(w, e, P, &(vec3){1, 2, 3});      /* a s c */
    cu_set(w, e, P, &(vec3){1, 2, 3});      /* s (same value: not changed) */
    cu_set(w, e, P, &(vec3){5, 2, 3});      /* s c */
    ((vec3 *)cu_get(w, e, P))->y = 9;        /* in place ... */
    cu_modified(w, e, P);                    /* ... c */
    CHECK_STR(all.seq, "ascsscc");
    CHECK_EQ_INT(removed_only.removed + removed_only.set, 0);
    cu_set(w, g, P, NULL);                   /* added with reflection defaults */
    CHECK_NEAR(((vec3 *)cu_get(w, g, P))->z, 3, 0);
    cu_set(w, f, P, &(vec3){4, 0, 0});
    /* Changed-set: each entity once, in the order of first change. */
    cu_entity out[8];
    int n = cu_changed_drain(w, P, out, 8);
    CHECK_EQ_INT(n, 3);
    CHECK(cu_entity_eq(out[0], e) && cu_entity_eq(out[1], g) && cu_entity_eq(out[2], f));
    CHECK_EQ_INT(cu_changed_drain(w, P, out, 8), 0);
    cu_set(w, f, P, &(vec3){4, 1, 0});
    cu_set(w, e, P, &(vec3){6, 1, 0});
    CHECK_EQ_INT(cu_changed_drain(w, P, out, 1), 1); /* bounded drain */
    CHECK(cu_entity_eq(out[0], f));
    cu_remove(w, e, P); /* e lost P: dropped from the set */
    CHECK_EQ_INT(cu_changed_drain(w, P, out, 8), 0);
    CHECK_EQ_INT(removed_only.removed, 1);
    CHECK_NEAR(removed_only.removed_value, 6, 0); /* value readable in REMOVED */
    cu_entity_destroy(w, f);                       /* destroy removes: REMOVED fires */
    CHECK_EQ_INT(removed_only.removed, 2);
    CHECK_NEAR(removed_only.removed_value, 4, 0);
    cu_observer_unregister(w, o);
    int before = all.set;
    cu_set(w, g, P, &(vec3){0});
    CHECK_EQ_INT(all.set, before);
    /* Deferred sets notify at the sync point. */
    cu_defer_begin(w);
    cu_entity_destroy(w, g);
    CHECK_EQ_INT(removed_only.removed, 2);
    cu_defer_end(w);
    CHECK_EQ_INT(removed_only.removed, 3);
    cu_world_destroy(w);
}

/* An observer that makes structural changes from inside the callback. */
static void on_added_spawn(cu_world *w, cu_entity e, cu_component c, uint32_t event, const void *value, void *user) {
    (void)e, (void)event, (void)value;
    int *depth = user;
    if (++*depth > 3) return;
    cu_entity n = cu_entity_create(w);
    cu_set(w, n, c, &(vec3){(double)*depth, 0, 0});
    CHECK(!cu_has(w, n, c)); /* deferred: applied after this callback */
}

TEST(ecs, observer_structural_changes_are_deferred) {
    cu_world *w = cu_world_make(NULL);
    cu_component P = cu_component_register(w, &(cu_component_desc){.name = "P", .size = sizeof(vec3)});
    int depth = 0;
    cu_observer_register(w, &(cu_observer_desc){.component = P, .events = CU_EVENT_ADDED, .fn = on_added_spawn, .user = &depth});
    cu_set(w, cu_entity_create(w), P, &(vec3){0});
    CHECK_EQ_INT(cu_component_count(w, P), 4); /* chain of 3 spawns applied at the same sync */
    CHECK_EQ_INT(depth, 4);
    cu_world_destroy(w);
}

static int g_runs;
static void sys_touch(cu_iter *it) {
    g_runs++;
    while (cu_iter_next(it)) ((vec3 *)cu_iter_column(it, 0))[0].x += 1;
}
static void sys_task(cu_iter *it) {
    (void)it;
    g_runs += 100;
}

TEST(ecs, system_skipping) {
    cu_world *w = cu_world_make(NULL);
    cu_component P = cu_component_register(w, &(cu_component_desc){.name = "P", .size = sizeof(vec3)});
    cu_component Q = cu_component_register(w, &(cu_component_desc){.name = "Q", .size = sizeof(vec3)});
    cu_system s_auto = cu_system_register(w, &(cu_system_desc){.name = "auto", .query = {.with = {P, Q}}, .fn = sys_touch});
    cu_system s_on = cu_system_register(w, &(cu_system_desc){.name = "on", .query = {.with = {P}}, .fn = sys_touch, .mode = CU_SYSTEM_ENABLED});
    cu_system s_task = cu_system_register(w, &(cu_system_desc){.name = "task", .phase = CU_ON_VALIDATE, .fn = sys_task});
    g_runs = 0;
    cu_world_progress(w, 0);
    CHECK_EQ_INT(g_runs, 101); /* auto skipped, enabled ran with nothing, the task ran */
    CHECK_EQ_INT(cu_system_get_stats(w, s_auto).skips, 1);
    CHECK_EQ_INT(cu_system_get_stats(w, s_auto).runs, 0);
    CHECK_EQ_INT(cu_system_get_stats(w, s_on).runs, 1);
    CHECK_EQ_INT(cu_system_get_stats(w, s_task).runs, 1);
    /* P alone does not match {P, Q}: still skipped. */
    cu_entity e = cu_entity_create(w);
    cu_set(w, e, P, &(vec3){0});
    cu_world_progress(w, 0);
    CHECK_EQ_INT(cu_system_get_stats(w, s_auto).skips, 2);
    cu_set(w, e, Q, &(vec3){0});
    cu_world_progress(w, 0);
    CHECK_EQ_INT(cu_system_get_stats(w, s_auto).runs, 1);
    /* The first run found by the skip check is handed to the system, not lost: x += 1 from auto
     * in this frame and from "on" in all three. */
    CHECK_NEAR(((vec3 *)cu_get(w, e, P))->x, 1 + 2, 0);
    cu_system_set_mode(w, s_auto, CU_SYSTEM_DISABLED);
    cu_world_progress(w, 0);
    CHECK_EQ_INT(cu_system_get_stats(w, s_auto).runs, 1);
    CHECK_EQ_INT(cu_system_get_stats(w, s_auto).skips, 3);
    cu_world_destroy(w);
}

/* A component with a dynamic array: reflection drives deep copy and free. */
typedef struct blob { double radius; vec3 *pts; int npts; char label[8]; } blob;
static const cu_field blob_fields[] = {
    CU_FIELD_NUM(blob, "radius", CU_F_F64, radius, 1, 10, 0, 1000, "m", 0, NULL),
    CU_FIELD_ARRAY(blob, "pts", pts, npts, vec3_type, 0, 0, NULL),
    CU_FIELD_STR(blob, "label", label, 8, 0, NULL),
};
static CU_TYPE(blob_type, blob, "blob", blob_fields);

TEST(ecs, reflection_field_access) {
    cu_world *w = cu_world_make(NULL);
    cu_component B = cu_component_register(w, &(cu_component_desc){.name = "blob", .size = sizeof(blob), .type = &blob_type});
    CHECK(cu_component_type(w, B) == &blob_type);
    CHECK(cu_component_lookup(w, "blob").id == B.id);
    CHECK_STR(cu_component_name(w, B), "blob");
    cu_entity e = cu_entity_create(w);
    CHECK(cu_set(w, e, B, NULL)); /* defaults from the table */
    void *obj = cu_get(w, e, B);
    /* Generic access by field name, the way the editor and scene loader do it. */
    const cu_type *t = cu_component_type(w, B);
    const cu_field *fr = cu_reflect_field(t, "radius");
    double v = 0;
    CHECK(cu_reflect_get_number(fr, obj, 0, &v));
    CHECK_NEAR(v, 10, 0);
    CHECK(cu_reflect_in_range(fr, 500) && !cu_reflect_in_range(fr, 2000));
    CHECK(cu_reflect_set_number(fr, obj, 0, 42.5));
    CHECK_NEAR(((blob *)cu_get(w, e, B))->radius, 42.5, 0);
    CHECK(cu_reflect_array_resize(cu_reflect_field(t, "pts"), obj, 2));
    CHECK_NEAR(((blob *)obj)->pts[1].z, 3, 0);
    /* cu_set copies deeply: the caller's array stays the caller's. */
    vec3 mine[3] = {{1, 1, 1}, {2, 2, 2}, {3, 3, 3}};
    blob src = {.radius = 5, .pts = mine, .npts = 3, .label = "abc"};
    CHECK(cu_set(w, e, B, &src)); /* old value (with its 2 points) freed: ASan would see a leak */
    blob *stored = cu_get(w, e, B);
    CHECK(stored->pts != mine);
    CHECK_EQ_INT(stored->npts, 3);
    CHECK(cu_reflect_equal(t, stored, &src));
    mine[2].x = 30;
    CHECK_NEAR(stored->pts[2].x, 3, 0);
    /* Set from its own pointer (get, edit, set) must not free what it copies from. */
    CHECK(cu_set(w, e, B, stored));
    CHECK_NEAR(((blob *)cu_get(w, e, B))->pts[1].y, 2, 0);
    /* Deferred deep set: copied at queue time, so the source may change afterwards. */
    cu_entity f = cu_entity_create(w);
    cu_defer_begin(w);
    cu_set(w, f, B, &src);
    mine[0].x = -1;
    cu_entity g = cu_entity_create(w);
    cu_set(w, g, B, &src);
    cu_entity_destroy(w, g); /* its queued value is freed at the sync */
    cu_defer_end(w);
    CHECK_NEAR(((blob *)cu_get(w, f, B))->pts[0].x, 1, 0);
    CHECK(!cu_entity_alive(w, g));
    cu_remove(w, f, B);
    /* Pending deep values are freed with the world too. */
    cu_defer_begin(w);
    cu_set(w, e, B, &src);
    cu_world_destroy(w); /* also frees e's stored blob */
}

TEST(ecs, bad_registration_is_reported) {
    cu_world *w = cu_world_make(&(cu_world_desc){0});
    cu_world_desc d = cu_world_desc_defaults(&(cu_world_desc){0});
    CHECK_EQ_INT(d.entity_capacity, 1024);
    CHECK_STR(d.name, "world");
    cu_test_capture_begin();
    CHECK(cu_component_register(w, &(cu_component_desc){.name = "P", .size = sizeof(vec3)}).id == 1);
    CHECK(cu_component_register(w, &(cu_component_desc){.name = "P", .size = sizeof(vec3)}).id == 0);
    CHECK(cu_component_register(w, &(cu_component_desc){.name = "Q", .size = 4, .type = &vec3_type}).id == 0);
    CHECK(cu_component_register(w, &(cu_component_desc){.size = 4}).id == 0);
    cu_test_capture_end();
    const char *log = cu_test_capture_text();
    CHECK(strstr(log, "ECS: component 'P' registered twice") != NULL);
    CHECK(strstr(log, "ECS: component 'Q': size 4 but its type 'vec3' has size 24") != NULL);
    CHECK(strstr(log, "ECS: component without a name") != NULL);
    cu_world_destroy(w);
}

static int count_runs(cu_world *w, const cu_query_desc *q, int *entities) {
    int runs = 0, n = 0;
    cu_iter it = cu_query_iter(w, q);
    while (cu_iter_next(&it)) runs++, n += it.count;
    if (entities) *entities = n;
    return runs;
}

static void sys_pack_touch(cu_iter *it) {
    while (cu_iter_next(it)) ((vec3 *)cu_iter_column(it, 0))[0].y += 0;
}

TEST(ecs, pack_realigns_scattered_sets) {
    cu_world *w = cu_world_make(NULL);
    cu_component P = cu_component_register(w, &(cu_component_desc){.name = "P", .size = sizeof(vec3), .track_changes = true});
    cu_component V = cu_component_register(w, &(cu_component_desc){.name = "V", .size = sizeof(int)});
    cu_component X = cu_component_register(w, &(cu_component_desc){.name = "X"});
    enum { N = 300 };
    cu_entity es[N];
    for (int i = 0; i < N; i++) {
        es[i] = cu_entity_create(w);
        cu_set(w, es[i], P, &(vec3){i, 0, 0});
    }
    for (int i = N - 1; i >= 0; i--) /* reverse order, and only two in three */
        if (i % 3) cu_set(w, es[i], V, &i);
    for (int i = 0; i < N; i += 10) cu_set(w, es[i + 1], X, NULL);
    cu_query_desc q = {.with = {P, V}, .without = {X}};
    int n0 = 0;
    int runs0 = count_runs(w, &q, &n0);
    CHECK(runs0 > 100);
    cu_entity drained[N];
    int nd0 = cu_changed_drain(w, P, drained, N); /* clear, then mark a few to see flags move */
    CHECK_EQ_INT(nd0, N);
    cu_modified(w, es[2], P);
    cu_modified(w, es[299], P);
    CHECK_EQ_INT(cu_query_pack(w, &q), n0);
    int n1 = 0;
    CHECK_EQ_INT(count_runs(w, &q, &n1), 1);
    CHECK_EQ_INT(n1, n0);
    /* Every entity still owns its own values after the rows moved. */
    int wrong = 0;
    for (int i = 0; i < N; i++) {
        vec3 *p = cu_get(w, es[i], P);
        int *v = cu_get(w, es[i], V);
        wrong += !p || p->x != i;
        wrong += (i % 3 != 0) != (v != NULL);
        if (v) wrong += *v != i;
    }
    CHECK_EQ_INT(wrong, 0);
    CHECK_EQ_INT(cu_changed_drain(w, P, drained, N), 2); /* dirty marks moved with their rows */
    /* A system with pack = true packs once after a scattered pass, then runs as one run. */
    cu_world *w2 = cu_world_make(NULL);
    cu_component A = cu_component_register(w2, &(cu_component_desc){.name = "A", .size = sizeof(vec3)});
    cu_component B = cu_component_register(w2, &(cu_component_desc){.name = "B", .size = sizeof(int)});
    for (int i = 0; i < N; i++) cu_set(w2, cu_entity_create(w2), A, &(vec3){0});
    cu_iter all = cu_query_iter(w2, &(cu_query_desc){.with = {A}});
    while (cu_iter_next(&all))
        for (int i = all.count - 1; i >= 0; i--) CHECK(cu_set(w2, all.entities[i], B, &i)); /* adding B moves no row of A */
    cu_system s = cu_system_register(w2, &(cu_system_desc){.name = "hot", .query = {.with = {A, B}}, .fn = sys_pack_touch, .pack = true});
    cu_world_progress(w2, 0);
    CHECK_EQ_INT(cu_system_get_stats(w2, s).packs, 0);
    cu_world_progress(w2, 0);
    CHECK_EQ_INT(cu_system_get_stats(w2, s).packs, 1);
    cu_world_progress(w2, 0);
    CHECK_EQ_INT(cu_system_get_stats(w2, s).packs, 1);
    CHECK_EQ_INT(count_runs(w2, &(cu_query_desc){.with = {A, B}}, NULL), 1);
    cu_world_destroy(w2);
    cu_world_destroy(w);
}
