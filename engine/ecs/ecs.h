/* ecs.h — the entity-component-system world: entities, components, queries, systems, deferred
 * structural changes and change notification (not a paper section: this is the runtime
 * every paper system — bake, blend, render — is registered into).
 *
 * Usage:
 *     cu_world *w = cu_world_make(&(cu_world_desc){0});               // zero means default
 *     cu_component pos = cu_component_register(w, &(cu_component_desc){
 *         .name = "position", .size = sizeof(vec3), .type = &vec3_type});
 *     cu_entity e = cu_entity_create(w);
 *     cu_set(w, e, pos, &(vec3){1, 2, 3});
 *     cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {pos, vel}});
 *     while (cu_iter_next(&it)) {                                       // one run at a time
 *         vec3 *p = cu_iter_column(&it, 0), *v = cu_iter_column(&it, 1);
 *         for (int i = 0; i < it.count; i++) ...p[i], v[i], it.entities[i]...
 *     }
 *     cu_world_destroy(w);
 *
 * Entities are 64-bit typed handles: index in the low 32 bits, generation in the high 32, never
 * 0. Destroying an entity bumps its slot's generation, so every old handle stops matching; a slot
 * whose generation would wrap is retired, so a handle is never reissued.
 *
 * Storage: one sparse set per component (paged sparse index → dense rows of handles + values);
 * see docs/ecs.md for why sparse sets rather than archetype tables. A query iterates the smallest
 * of its sets and yields *runs*: maximal stretches where every term's rows are consecutive, so
 * entities whose components were added in the same order iterate as plain arrays. Iteration
 * allocates nothing.
 *
 * Pointers from cu_get / cu_iter_column stay valid until the next structural change of that
 * component (add, remove, destroy). Inside systems and between cu_defer_begin/end, structural
 * changes and cu_set are queued and applied at one sync point, so iteration is never disturbed.
 *
 * Threads: a world belongs to one thread (the main thread). Worker jobs never touch it; they post
 * results that the main thread applies (engine/jobs).
 *
 * Errors: stale handles and failed allocations return false / a 0 handle and log with tag "ECS";
 * an unregistered component id or a call outside the rules is a programmer mistake (CU_CHECK).
 */
#ifndef CU_ECS_H
#define CU_ECS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "ecs/reflect.h"

typedef struct cu_world cu_world;

/* Typed handles: 0 is invalid; mixing kinds fails to compile. */
typedef struct cu_entity { uint64_t id; } cu_entity;
typedef struct cu_component { uint32_t id; } cu_component;
typedef struct cu_system { uint32_t id; } cu_system;
typedef struct cu_observer { uint32_t id; } cu_observer;

static inline uint32_t cu_entity_index(cu_entity e) { return (uint32_t)(e.id & 0xffffffffu); }
static inline uint32_t cu_entity_generation(cu_entity e) { return (uint32_t)(e.id >> 32); }
static inline bool cu_entity_eq(cu_entity a, cu_entity b) { return a.id == b.id; }

/* ---- world ---------------------------------------------------------------------------------- */

typedef struct cu_world_desc {
    int entity_capacity; /* entity slots reserved up front; 0 = 1024 */
    int max_commands;    /* deferred commands per sync point before a warning; 0 = 1 << 20 */
    const char *name;    /* for log lines; NULL = "world" */
} cu_world_desc;

/* Resolve the zeros of a desc to the defaults actually used. */
cu_world_desc cu_world_desc_defaults(const cu_world_desc *desc);
/* NULL desc = all defaults. Returns NULL (logged) on OOM. Release with cu_world_destroy. */
cu_world *cu_world_make(const cu_world_desc *desc);
/* Frees every component value (deep, through reflection), queued command, system and observer.
 * No events fire. */
void cu_world_destroy(cu_world *w);

/* ---- entities ------------------------------------------------------------------------------- */

/* A new live entity with no components; {0} (logged) when out of memory or slots. Safe while
 * deferred: the handle is reserved at once, the components it is given arrive at the sync point. */
cu_entity cu_entity_create(cu_world *w);
/* Destroy (removing every component, REMOVED events first). Deferred while deferring. Returns
 * false for a handle that is not alive. */
bool cu_entity_destroy(cu_world *w, cu_entity e);
bool cu_entity_alive(const cu_world *w, cu_entity e);
/* Live entities. */
int cu_entity_count(const cu_world *w);

/* ---- components ----------------------------------------------------------------------------- */

typedef struct cu_component_desc {
    const char *name;     /* unique; required */
    size_t size;          /* bytes of one value; 0 = a tag (no data) */
    const cu_type *type;  /* reflection table (may be NULL); with one, values are deep-copied on
                             set and deep-freed on remove, and CHANGED compares field by field */
    bool track_changes;   /* keep a changed-set drained with cu_changed_drain */
} cu_component_desc;

/* Returns {0} (logged) for a missing/duplicate name or a size that disagrees with type->size. */
cu_component cu_component_register(cu_world *w, const cu_component_desc *desc);
cu_component cu_component_lookup(const cu_world *w, const char *name);
const char *cu_component_name(const cu_world *w, cu_component c);
size_t cu_component_size(const cu_world *w, cu_component c);
const cu_type *cu_component_type(const cu_world *w, cu_component c);
/* Entities that have c. */
int cu_component_count(const cu_world *w, cu_component c);

/* Copy *value into e's c (adding it if absent). The world keeps its own copy (deep when c has a
 * reflection table); the caller keeps ownership of *value. value may be NULL for a tag, or to
 * add a component with its reflection defaults (zeros without a table). Deferred while
 * deferring. Returns false for a dead entity or OOM. */
bool cu_set(cu_world *w, cu_entity e, cu_component c, const void *value);
/* Pointer to e's c, or NULL. Writing through it is allowed; call cu_modified to notify. */
void *cu_get(const cu_world *w, cu_entity e, cu_component c);
bool cu_has(const cu_world *w, cu_entity e, cu_component c);
/* Remove e's c (REMOVED event first). False if e had no c; while deferring it is queued (true)
 * whenever e is alive, because a set queued before it may add c by the sync point. */
bool cu_remove(cu_world *w, cu_entity e, cu_component c);
/* Report an in-place change made through cu_get / a query column: fires CHANGED. */
void cu_modified(cu_world *w, cu_entity e, cu_component c);

/* ---- change notification -------------------------------------------------------------------- */

enum {
    CU_EVENT_ADDED = 1u << 0,   /* c appeared on e */
    CU_EVENT_SET = 1u << 1,     /* every cu_set, including the first */
    CU_EVENT_CHANGED = 1u << 2, /* the value differs from before (or was added, or cu_modified) */
    CU_EVENT_REMOVED = 1u << 3, /* c is about to go (explicitly or with e); value still readable */
};

/* Runs on the world's thread, right after the change (or at the sync point when deferred).
 * Structural changes made in a callback are deferred and applied in the same sync. */
typedef void (*cu_observer_fn)(cu_world *w, cu_entity e, cu_component c, uint32_t event, const void *value, void *user);

typedef struct cu_observer_desc {
    cu_component component; /* required */
    uint32_t events;        /* CU_EVENT_* mask; 0 = all */
    cu_observer_fn fn;      /* required */
    void *user;
} cu_observer_desc;

cu_observer cu_observer_register(cu_world *w, const cu_observer_desc *desc);
void cu_observer_unregister(cu_world *w, cu_observer o);

/* Move up to max entities whose c CHANGED since the last drain into out (in the order they first
 * changed, each once; entities that have since lost c are dropped). Needs track_changes.
 * Returns how many were written; call again while it returns max. */
int cu_changed_drain(cu_world *w, cu_component c, cu_entity *out, int max);

/* ---- queries -------------------------------------------------------------------------------- */

#define CU_QUERY_MAX_TERMS 8
#define CU_QUERY_MAX_WITHOUT 4

/* Terms end at the first {0}. A query with no `with` term matches nothing. */
typedef struct cu_query_desc {
    cu_component with[CU_QUERY_MAX_TERMS];
    cu_component without[CU_QUERY_MAX_WITHOUT];
} cu_query_desc;

typedef struct cu_iter {
    /* valid after cu_iter_next returned true */
    int count;                  /* entities in this run */
    const cu_entity *entities;  /* count handles */
    void *columns[CU_QUERY_MAX_TERMS]; /* column t: count consecutive values of with[t] */
    /* set by the system runner */
    cu_world *world;
    double dt;
    void *user;
    /* private */
    void *tp_[CU_QUERY_MAX_TERMS];  /* term pools */
    void *wp_[CU_QUERY_MAX_WITHOUT]; /* excluded pools */
    int nterms_, nwithout_, driver_;
    uint32_t pos_, runs_, seen_;
    bool primed_;
} cu_iter;

/* Start iterating (allocates nothing; the iterator lives on the stack). */
cu_iter cu_query_iter(cu_world *w, const cu_query_desc *q);
/* Advance to the next run; false when done. */
bool cu_iter_next(cu_iter *it);
static inline void *cu_iter_column(const cu_iter *it, int term) { return it->columns[term]; }
/* Matching entities (walks the query). */
int cu_query_count(cu_world *w, const cu_query_desc *q);
/* Reorder the sets of q's `with` terms so that the matching entities occupy the first rows of
 * each, in the same order: the query then iterates as one run. A structural change (pointers
 * move); not while iterating or deferred. Returns the matching count, -1 (logged) on OOM. */
int cu_query_pack(cu_world *w, const cu_query_desc *q);

/* ---- systems and phases --------------------------------------------------------------------- */

/* Fixed phases, run in this order by cu_world_progress. */
typedef enum cu_system_phase {
    CU_ON_LOAD = 0,
    CU_ON_UPDATE,
    CU_ON_BAKE_DISPATCH,
    CU_ON_BLEND,
    CU_ON_PRE_RENDER,
    CU_ON_RENDER,
    CU_ON_VALIDATE,
    CU_PHASE_COUNT_
} cu_system_phase;

const char *cu_system_phase_name(cu_system_phase p);

typedef enum cu_system_mode {
    CU_SYSTEM_AUTO = 0,  /* run when its query matches something (systems without terms always run) */
    CU_SYSTEM_ENABLED,   /* always run (explicitly enabled, e.g. by the scene) */
    CU_SYSTEM_DISABLED,  /* never run */
} cu_system_mode;

/* Called once per progress with an iterator on the system's query (not yet advanced): loop
 * `while (cu_iter_next(it))`. it->dt, it->user and it->world are set. */
typedef void (*cu_system_fn)(cu_iter *it);

typedef struct cu_system_desc {
    const char *name;      /* for logs and stats; NULL = "system" */
    cu_system_phase phase;
    cu_query_desc query;
    cu_system_fn fn;       /* required */
    void *user;
    cu_system_mode mode;
    bool pack;             /* when a pass found its entities scattered over many short runs,
                              cu_query_pack before the next pass (for a hot system; two packing
                              systems over the same sets in different orders would fight) */
} cu_system_desc;

typedef struct cu_system_stats {
    uint64_t runs;   /* progress calls where the system ran */
    uint64_t skips;  /* progress calls where it was skipped (AUTO with nothing to match, or DISABLED) */
    uint64_t packs;  /* cu_query_pack calls made for it (pack = true) */
} cu_system_stats;

cu_system cu_system_register(cu_world *w, const cu_system_desc *desc);
void cu_system_set_mode(cu_world *w, cu_system s, cu_system_mode mode);
cu_system_stats cu_system_get_stats(const cu_world *w, cu_system s);
cu_system cu_system_lookup(const cu_world *w, const char *name);

/* Run every phase in order; within a phase, systems in registration order. Each system runs
 * deferred; the commands of a phase are applied at the end of that phase (its sync point), so
 * phase P+1 sees what phase P created. */
void cu_world_progress(cu_world *w, double dt);
/* Frames progressed so far. */
uint64_t cu_world_frame(const cu_world *w);

/* ---- deferred commands ---------------------------------------------------------------------- */

/* Nestable. While deferring, create reserves a handle and destroy/set/remove are queued; the
 * outermost cu_defer_end applies them in order (the sync point). */
void cu_defer_begin(cu_world *w);
void cu_defer_end(cu_world *w);
bool cu_is_deferred(const cu_world *w);
/* Commands applied at sync points so far (for tests and stats). */
uint64_t cu_world_commands_applied(const cu_world *w);

#endif
