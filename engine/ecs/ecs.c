/* ecs.c — the world: entity slots with generations, one sparse set per component, run-yielding
 * queries, phased systems, the deferred command buffer and change notification (docs/ecs.md).
 *
 * Why sparse sets (docs/ecs.md has the long form): cumulus has few component kinds and adds or
 * removes them per cloud when a bake starts or finishes; a sparse set makes add/remove O(1)
 * without moving the entity's other components, and a query over the smallest set visits only
 * candidates. Rows of different sets line up when components are added in the same order, and
 * the iterator hands such stretches out as arrays, which recovers the archetype-style inner loop.
 *
 * Re-entrancy rule: every public mutation outside a defer scope runs inside an implicit one, so an
 * observer callback can never change storage under the operation that called it; whatever the
 * callback does is applied right after, at the same sync point.
 */
#include "ecs/ecs.h"

#include <stdlib.h>
#include <string.h>

#include "core/log.h"
#include "core/util.h"

#define TAG "ECS"
#define PAGE_BITS 12u
#define PAGE_LEN (1u << PAGE_BITS)
#define PAGE_MASK (PAGE_LEN - 1u)
#define ARENA_ALIGN 16u

typedef struct pool {
    char *name;
    size_t size;
    const cu_type *type;
    bool deep;  /* type owns dynamic arrays: copy/free through reflection */
    bool track; /* changed-set kept */
    uint32_t **pages; /* sparse: entity index -> row + 1 (0 = absent) */
    uint32_t npages;
    cu_entity *dense;
    char *data;
    uint8_t *dirty; /* per row, when track */
    uint32_t count, cap;
    cu_entity *changed;
    uint32_t nchanged, capchanged;
    uint32_t listen; /* union of the events observers want */
    char tag_dummy;  /* what cu_get returns for a tag */
} pool;

typedef struct obs {
    cu_observer_desc d;
    bool live;
} obs;

typedef struct sys {
    cu_system_desc d;
    char *name;
    cu_system_stats st;
    bool want_pack;
} sys;

enum { CMD_DESTROY, CMD_SET, CMD_REMOVE };

typedef struct cmd {
    int kind;
    uint32_t comp; /* pool index */
    cu_entity e;
    size_t off; /* value in the arena */
    bool has_value;
} cmd;

struct cu_world {
    cu_world_desc desc;
    uint32_t *gen;
    uint8_t *alive;
    uint32_t nslots, capslots;
    uint32_t *freelist;
    uint32_t nfree, capfree;
    int live;
    pool **pools;
    uint32_t npools, cappools;
    obs *obs;
    uint32_t nobs, capobs;
    sys *systems;
    uint32_t nsys, capsys;
    int defer_depth;
    bool flushing, warned_cmds;
    cmd *cmds;
    uint32_t ncmds, capcmds;
    char *arena;
    size_t arena_len, arena_cap;
    char *scratch; /* one component value, for deep set */
    size_t scratch_cap;
    uint64_t frame, applied;
};

/* Grow *p (of elem-sized items, capacity *cap) to hold at least need items (cu_grow, with the
 * world's 32-bit counts). */
static bool grow(void **p, uint32_t *cap, uint64_t need, size_t elem) {
    if (need > UINT32_MAX) return false;
    size_t c = *cap;
    if (!cu_grow(p, &c, (size_t)need, elem, 16, UINT32_MAX)) return false;
    *cap = (uint32_t)c;
    return true;
}

static pool *pool_of(const cu_world *w, cu_component c) {
    CU_CHECK(c.id >= 1 && c.id <= w->npools, "unregistered component id");
    return w->pools[c.id - 1];
}

static inline uint32_t sparse_get(const pool *p, uint32_t idx) {
    uint32_t pg = idx >> PAGE_BITS;
    if (pg >= p->npages || !p->pages[pg]) return 0;
    return p->pages[pg][idx & PAGE_MASK];
}

static bool sparse_put(pool *p, uint32_t idx, uint32_t v) {
    uint32_t pg = idx >> PAGE_BITS;
    if (pg >= p->npages) {
        if (v == 0) return true;
        uint32_t n = pg + 1;
        uint32_t **np = realloc(p->pages, (size_t)n * sizeof *np);
        if (!np) return false;
        memset(np + p->npages, 0, (size_t)(n - p->npages) * sizeof *np);
        p->pages = np;
        p->npages = n;
    }
    if (!p->pages[pg]) {
        if (v == 0) return true;
        p->pages[pg] = calloc(PAGE_LEN, sizeof(uint32_t));
        if (!p->pages[pg]) return false;
    }
    p->pages[pg][idx & PAGE_MASK] = v;
    return true;
}

static void *row_ptr(pool *p, uint32_t row) { return p->size ? p->data + (size_t)row * p->size : &p->tag_dummy; }

/* Append a row for e; returns row + 1, or 0 on OOM. */
static uint32_t pool_add_row(pool *p, cu_entity e) {
    if (p->count == p->cap) {
        uint32_t nc = p->cap ? p->cap * 2 : 64;
        cu_entity *nd = realloc(p->dense, (size_t)nc * sizeof *nd);
        if (!nd) return 0;
        p->dense = nd;
        if (p->size) {
            char *ndata = realloc(p->data, (size_t)nc * p->size);
            if (!ndata) return 0;
            p->data = ndata;
        }
        if (p->track) {
            uint8_t *ndirty = realloc(p->dirty, nc);
            if (!ndirty) return 0;
            p->dirty = ndirty;
        }
        p->cap = nc;
    }
    uint32_t row = p->count;
    if (!sparse_put(p, cu_entity_index(e), row + 1)) return 0;
    p->dense[row] = e;
    if (p->track) p->dirty[row] = 0;
    p->count++;
    return row + 1;
}

/* Swap-remove: the last row fills the hole so the set stays dense. */
static void pool_remove_row(pool *p, uint32_t idx) {
    uint32_t row = sparse_get(p, idx) - 1, last = p->count - 1;
    if (row != last) {
        p->dense[row] = p->dense[last];
        if (p->size) memcpy(p->data + (size_t)row * p->size, p->data + (size_t)last * p->size, p->size);
        if (p->track) p->dirty[row] = p->dirty[last];
        sparse_put(p, cu_entity_index(p->dense[row]), row + 1);
    }
    sparse_put(p, idx, 0);
    p->count--;
}

static bool alive(const cu_world *w, cu_entity e) {
    uint32_t idx = cu_entity_index(e);
    return e.id != 0 && idx < w->nslots && w->alive[idx] && w->gen[idx] == cu_entity_generation(e);
}

static void emit(cu_world *w, uint32_t pi, cu_entity e, uint32_t event) {
    if (!(w->pools[pi]->listen & event)) return;
    cu_component c = {pi + 1};
    /* By index: a callback may register observers (realloc). Storage cannot move meanwhile:
     * we are inside a defer scope, so the value pointer is fetched once per callback anyway. */
    for (uint32_t k = 0; k < w->nobs; k++) {
        obs o = w->obs[k];
        if (!o.live || o.d.component.id != c.id || !(o.d.events & event)) continue;
        const void *v = cu_get(w, e, c);
        if (!v) return; /* removed by an earlier callback's immediate effect: nothing to report */
        o.d.fn(w, e, c, event, v, o.d.user);
    }
}

static void mark_changed(cu_world *w, uint32_t pi, cu_entity e, uint32_t row) {
    pool *p = w->pools[pi];
    if (p->track && !p->dirty[row]) {
        if (grow((void **)&p->changed, &p->capchanged, (uint64_t)p->nchanged + 1, sizeof(cu_entity))) {
            p->dirty[row] = 1;
            p->changed[p->nchanged++] = e;
        } else {
            CU_ERROR(TAG, "out of memory tracking changes of '%s'", p->name);
        }
    }
    emit(w, pi, e, CU_EVENT_CHANGED);
}

/* The value was built elsewhere (arena) and is moved in; on failure it is released here. */
static void drop_owned(pool *p, void *value) {
    if (value && p->deep) cu_reflect_free(p->type, value);
}

static bool values_equal(const pool *p, const void *a, const void *b) {
    if (p->type) return cu_reflect_equal(p->type, a, b);
    return memcmp(a, b, p->size) == 0;
}

static bool ensure_scratch(cu_world *w, size_t n) {
    if (n <= w->scratch_cap) return true;
    char *s = realloc(w->scratch, n);
    if (!s) return false;
    w->scratch = s;
    w->scratch_cap = n;
    return true;
}

/* Apply a set now. `owned`: value is a deep copy that the world takes over (from the arena). */
static bool set_now(cu_world *w, cu_entity e, uint32_t pi, const void *value, bool owned) {
    pool *p = w->pools[pi];
    uint32_t idx = cu_entity_index(e);
    uint32_t r = sparse_get(p, idx);
    bool added = r == 0, changed = true;
    bool want_changed = p->track || (p->listen & CU_EVENT_CHANGED);
    if (added) {
        r = pool_add_row(p, e);
        if (!r) {
            CU_ERROR(TAG, "out of memory adding '%s'", p->name);
            if (owned) drop_owned(p, (void *)value);
            return false;
        }
        if (p->size) {
            void *dst = row_ptr(p, r - 1);
            if (!value) {
                if (p->type) cu_reflect_defaults(p->type, dst);
                else memset(dst, 0, p->size);
            } else if (owned || !p->deep) {
                memcpy(dst, value, p->size);
            } else if (!cu_reflect_copy(p->type, dst, value)) {
                pool_remove_row(p, idx);
                CU_ERROR(TAG, "out of memory copying '%s'", p->name);
                return false;
            }
        }
    } else if (p->size) {
        void *dst = row_ptr(p, r - 1);
        const void *nv = value;
        if (!value) {
            /* Setting "no value" on an existing component keeps it: only SET fires. */
            changed = false;
        } else if (p->deep) {
            if (!owned) {
                if (!ensure_scratch(w, p->size) || !cu_reflect_copy(p->type, w->scratch, value)) {
                    CU_ERROR(TAG, "out of memory copying '%s'", p->name);
                    return false;
                }
                nv = w->scratch;
            }
            if (want_changed) changed = !values_equal(p, dst, nv);
            cu_reflect_free(p->type, dst);
            memcpy(dst, nv, p->size);
        } else {
            if (want_changed) changed = !values_equal(p, dst, value);
            memmove(dst, value, p->size); /* value may be dst itself (from cu_get) */
        }
    } else {
        changed = false; /* a tag that is already there */
    }
    if (added) emit(w, pi, e, CU_EVENT_ADDED);
    emit(w, pi, e, CU_EVENT_SET);
    if (changed) {
        uint32_t row = sparse_get(p, idx);
        if (row) mark_changed(w, pi, e, row - 1);
    }
    return true;
}

static bool remove_now(cu_world *w, cu_entity e, uint32_t pi) {
    pool *p = w->pools[pi];
    uint32_t idx = cu_entity_index(e);
    if (!sparse_get(p, idx)) return false;
    emit(w, pi, e, CU_EVENT_REMOVED);
    uint32_t r = sparse_get(p, idx);
    if (!r) return true;
    if (p->deep) cu_reflect_free(p->type, row_ptr(p, r - 1));
    pool_remove_row(p, idx);
    return true;
}

static void free_slot(cu_world *w, uint32_t idx) {
    w->alive[idx] = 0;
    w->live--;
    if (w->gen[idx] == UINT32_MAX) return; /* retired: its handles can never be reissued */
    w->gen[idx]++;
    if (grow((void **)&w->freelist, &w->capfree, (uint64_t)w->nfree + 1, sizeof(uint32_t)))
        w->freelist[w->nfree++] = idx;
}

static void destroy_now(cu_world *w, cu_entity e) {
    uint32_t idx = cu_entity_index(e);
    for (uint32_t pi = 0; pi < w->npools; pi++)
        if (sparse_get(w->pools[pi], idx)) remove_now(w, e, pi);
    free_slot(w, idx);
}

/* ---- deferred commands ---------------------------------------------------------------------- */

static bool push_cmd(cu_world *w, int kind, cu_entity e, uint32_t pi, const void *value) {
    if (!grow((void **)&w->cmds, &w->capcmds, (uint64_t)w->ncmds + 1, sizeof(cmd))) {
        CU_ERROR(TAG, "out of memory queueing a command");
        return false;
    }
    cmd c = {.kind = kind, .comp = pi, .e = e};
    if (kind == CMD_SET && value) {
        pool *p = w->pools[pi];
        if (p->size) {
            size_t off = (w->arena_len + ARENA_ALIGN - 1) & ~(size_t)(ARENA_ALIGN - 1);
            size_t need = off + p->size;
            if (need > w->arena_cap) {
                size_t nc = w->arena_cap ? w->arena_cap : 4096;
                while (nc < need) nc *= 2;
                char *na = realloc(w->arena, nc);
                if (!na) {
                    CU_ERROR(TAG, "out of memory queueing a value of '%s'", p->name);
                    return false;
                }
                w->arena = na;
                w->arena_cap = nc;
            }
            if (p->deep) {
                if (!cu_reflect_copy(p->type, w->arena + off, value)) {
                    CU_ERROR(TAG, "out of memory queueing a value of '%s'", p->name);
                    return false;
                }
            } else {
                memcpy(w->arena + off, value, p->size);
            }
            w->arena_len = need;
            c.off = off;
            c.has_value = true;
        }
    }
    w->cmds[w->ncmds++] = c;
    if (!w->warned_cmds && w->ncmds > (uint32_t)w->desc.max_commands) {
        w->warned_cmds = true;
        CU_WARN(TAG, "%s: more than %d deferred commands before one sync point", w->desc.name, w->desc.max_commands);
    }
    return true;
}

/* The sync point: apply queued commands in order, including those queued by observers while
 * applying (the loop sees the count grow). */
static void flush(cu_world *w) {
    if (w->flushing) return;
    w->flushing = true;
    w->defer_depth++;
    for (uint32_t i = 0; i < w->ncmds; i++) {
        cmd c = w->cmds[i];
        void *value = c.has_value ? w->arena + c.off : NULL;
        w->applied++;
        switch (c.kind) {
        case CMD_DESTROY:
            if (alive(w, c.e)) destroy_now(w, c.e);
            break;
        case CMD_SET:
            if (alive(w, c.e)) set_now(w, c.e, c.comp, value, true);
            else drop_owned(w->pools[c.comp], value);
            break;
        case CMD_REMOVE:
            if (alive(w, c.e)) remove_now(w, c.e, c.comp);
            break;
        }
    }
    w->ncmds = 0;
    w->arena_len = 0;
    w->warned_cmds = false;
    w->defer_depth--;
    w->flushing = false;
}

void cu_defer_begin(cu_world *w) { w->defer_depth++; }

void cu_defer_end(cu_world *w) {
    CU_CHECK(w->defer_depth > 0, "cu_defer_end without cu_defer_begin");
    if (--w->defer_depth == 0) flush(w);
}

bool cu_is_deferred(const cu_world *w) { return w->defer_depth > 0; }
uint64_t cu_world_commands_applied(const cu_world *w) { return w->applied; }

/* ---- world ---------------------------------------------------------------------------------- */

cu_world_desc cu_world_desc_defaults(const cu_world_desc *desc) {
    cu_world_desc d = desc ? *desc : (cu_world_desc){0};
    if (d.entity_capacity <= 0) d.entity_capacity = 1024;
    if (d.max_commands <= 0) d.max_commands = 1 << 20;
    if (!d.name) d.name = "world";
    return d;
}

cu_world *cu_world_make(const cu_world_desc *desc) {
    cu_world *w = calloc(1, sizeof *w);
    if (!w) {
        CU_ERROR(TAG, "out of memory creating a world");
        return NULL;
    }
    w->desc = cu_world_desc_defaults(desc);
    uint32_t cap = (uint32_t)w->desc.entity_capacity;
    w->gen = malloc((size_t)cap * sizeof *w->gen);
    w->alive = malloc(cap);
    if (!w->gen || !w->alive) {
        CU_ERROR(TAG, "out of memory reserving %u entities", cap);
        cu_world_destroy(w);
        return NULL;
    }
    w->capslots = cap;
    return w;
}

void cu_world_destroy(cu_world *w) {
    if (!w) return;
    for (uint32_t i = 0; i < w->ncmds; i++) {
        cmd c = w->cmds[i];
        if (c.has_value) drop_owned(w->pools[c.comp], w->arena + c.off);
    }
    for (uint32_t pi = 0; pi < w->npools; pi++) {
        pool *p = w->pools[pi];
        if (p->deep)
            for (uint32_t r = 0; r < p->count; r++) cu_reflect_free(p->type, row_ptr(p, r));
        for (uint32_t g = 0; g < p->npages; g++) free(p->pages[g]);
        free(p->pages);
        free(p->dense);
        free(p->data);
        free(p->dirty);
        free(p->changed);
        free(p->name);
        free(p);
    }
    for (uint32_t s = 0; s < w->nsys; s++) free(w->systems[s].name);
    free(w->pools);
    free(w->obs);
    free(w->systems);
    free(w->cmds);
    free(w->arena);
    free(w->scratch);
    free(w->gen);
    free(w->alive);
    free(w->freelist);
    free(w);
}

uint64_t cu_world_frame(const cu_world *w) { return w->frame; }

/* ---- entities ------------------------------------------------------------------------------- */

cu_entity cu_entity_create(cu_world *w) {
    uint32_t idx;
    if (w->nfree) {
        idx = w->freelist[--w->nfree];
    } else {
        if (w->nslots == UINT32_MAX) {
            CU_ERROR(TAG, "%s: out of entity slots", w->desc.name);
            return (cu_entity){0};
        }
        if (w->nslots == w->capslots) {
            /* Both arrays grow to the same capacity; capslots moves only once both did. */
            uint32_t c1 = w->capslots, c2 = w->capslots;
            bool ok = grow((void **)&w->gen, &c1, (uint64_t)w->nslots + 1, sizeof *w->gen) &&
                      grow((void **)&w->alive, &c2, (uint64_t)w->nslots + 1, 1);
            if (!ok) {
                CU_ERROR(TAG, "%s: out of memory creating an entity", w->desc.name);
                return (cu_entity){0};
            }
            w->capslots = c1 < c2 ? c1 : c2;
        }
        idx = w->nslots++;
        w->gen[idx] = 1;
    }
    w->alive[idx] = 1;
    w->live++;
    return (cu_entity){((uint64_t)w->gen[idx] << 32) | idx};
}

bool cu_entity_destroy(cu_world *w, cu_entity e) {
    if (!alive(w, e)) return false;
    if (w->defer_depth > 0) return push_cmd(w, CMD_DESTROY, e, 0, NULL);
    cu_defer_begin(w);
    destroy_now(w, e);
    cu_defer_end(w);
    return true;
}

bool cu_entity_alive(const cu_world *w, cu_entity e) { return alive(w, e); }
int cu_entity_count(const cu_world *w) { return w->live; }

/* ---- components ----------------------------------------------------------------------------- */

static bool type_has_arrays(const cu_type *t) {
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->type == CU_F_ARRAY) return true;
        if (f->type == CU_F_STRUCT && f->sub && type_has_arrays(f->sub)) return true;
    }
    return false;
}

cu_component cu_component_register(cu_world *w, const cu_component_desc *d) {
    if (!d || !d->name || !d->name[0]) {
        CU_ERROR(TAG, "component without a name");
        return (cu_component){0};
    }
    if (cu_component_lookup(w, d->name).id) {
        CU_ERROR(TAG, "component '%s' registered twice", d->name);
        return (cu_component){0};
    }
    if (d->type && d->type->size && d->type->size != d->size) {
        CU_ERROR(TAG, "component '%s': size %zu but its type '%s' has size %zu", d->name, d->size,
                 d->type->name ? d->type->name : "?", d->type->size);
        return (cu_component){0};
    }
    if (!grow((void **)&w->pools, &w->cappools, (uint64_t)w->npools + 1, sizeof(pool *))) goto oom;
    pool *p = calloc(1, sizeof *p);
    if (!p) goto oom;
    p->name = strdup(d->name);
    if (!p->name) {
        free(p);
        goto oom;
    }
    p->size = d->size;
    p->type = d->type;
    p->deep = d->type && d->size && type_has_arrays(d->type);
    p->track = d->track_changes;
    w->pools[w->npools++] = p;
    return (cu_component){w->npools};
oom:
    CU_ERROR(TAG, "out of memory registering component '%s'", d->name);
    return (cu_component){0};
}

cu_component cu_component_lookup(const cu_world *w, const char *name) {
    if (!name) return (cu_component){0};
    for (uint32_t i = 0; i < w->npools; i++)
        if (!strcmp(w->pools[i]->name, name)) return (cu_component){i + 1};
    return (cu_component){0};
}

const char *cu_component_name(const cu_world *w, cu_component c) { return pool_of(w, c)->name; }
size_t cu_component_size(const cu_world *w, cu_component c) { return pool_of(w, c)->size; }
const cu_type *cu_component_type(const cu_world *w, cu_component c) { return pool_of(w, c)->type; }
int cu_component_count(const cu_world *w, cu_component c) { return (int)pool_of(w, c)->count; }

bool cu_set(cu_world *w, cu_entity e, cu_component c, const void *value) {
    pool *p = pool_of(w, c);
    if (!alive(w, e)) {
        CU_WARN(TAG, "set '%s' on an entity that is not alive (%#llx)", p->name, (unsigned long long)e.id);
        return false;
    }
    if (w->defer_depth > 0) return push_cmd(w, CMD_SET, e, c.id - 1, value);
    cu_defer_begin(w);
    bool ok = set_now(w, e, c.id - 1, value, false);
    cu_defer_end(w);
    return ok;
}

void *cu_get(const cu_world *w, cu_entity e, cu_component c) {
    pool *p = pool_of(w, c);
    if (!alive(w, e)) return NULL;
    uint32_t r = sparse_get(p, cu_entity_index(e));
    return r ? row_ptr(p, r - 1) : NULL;
}

bool cu_has(const cu_world *w, cu_entity e, cu_component c) {
    pool *p = pool_of(w, c);
    return alive(w, e) && sparse_get(p, cu_entity_index(e)) != 0;
}

bool cu_remove(cu_world *w, cu_entity e, cu_component c) {
    pool_of(w, c); /* checks the id */
    if (!alive(w, e)) return false;
    /* Deferred: queued even when c is absent now, since a set queued before it may add c. */
    if (w->defer_depth > 0) return push_cmd(w, CMD_REMOVE, e, c.id - 1, NULL);
    cu_defer_begin(w);
    bool ok = remove_now(w, e, c.id - 1);
    cu_defer_end(w);
    return ok;
}

void cu_modified(cu_world *w, cu_entity e, cu_component c) {
    pool *p = pool_of(w, c);
    if (!alive(w, e)) return;
    uint32_t r = sparse_get(p, cu_entity_index(e));
    if (!r) return;
    cu_defer_begin(w);
    mark_changed(w, c.id - 1, e, r - 1);
    cu_defer_end(w);
}

/* ---- observers and the changed-set ---------------------------------------------------------- */

static void recompute_listen(cu_world *w, uint32_t pi) {
    uint32_t m = 0;
    for (uint32_t k = 0; k < w->nobs; k++)
        if (w->obs[k].live && w->obs[k].d.component.id == pi + 1) m |= w->obs[k].d.events;
    w->pools[pi]->listen = m;
}

cu_observer cu_observer_register(cu_world *w, const cu_observer_desc *d) {
    CU_CHECK(d && d->fn, "observer needs a callback");
    pool_of(w, d->component);
    if (!grow((void **)&w->obs, &w->capobs, (uint64_t)w->nobs + 1, sizeof(obs))) {
        CU_ERROR(TAG, "out of memory registering an observer");
        return (cu_observer){0};
    }
    obs o = {.d = *d, .live = true};
    if (!o.d.events) o.d.events = CU_EVENT_ADDED | CU_EVENT_SET | CU_EVENT_CHANGED | CU_EVENT_REMOVED;
    w->obs[w->nobs++] = o;
    recompute_listen(w, d->component.id - 1);
    return (cu_observer){w->nobs};
}

void cu_observer_unregister(cu_world *w, cu_observer o) {
    if (o.id < 1 || o.id > w->nobs || !w->obs[o.id - 1].live) return;
    w->obs[o.id - 1].live = false;
    recompute_listen(w, w->obs[o.id - 1].d.component.id - 1);
}

int cu_changed_drain(cu_world *w, cu_component c, cu_entity *out, int max) {
    pool *p = pool_of(w, c);
    CU_CHECK(p->track, "cu_changed_drain needs track_changes");
    int n = 0;
    uint32_t i = 0;
    for (; i < p->nchanged && n < max; i++) {
        cu_entity e = p->changed[i];
        if (!alive(w, e)) continue;
        uint32_t r = sparse_get(p, cu_entity_index(e));
        if (!r || !p->dirty[r - 1]) continue; /* lost c, or a duplicate already reported */
        p->dirty[r - 1] = 0;
        out[n++] = e;
    }
    memmove(p->changed, p->changed + i, (size_t)(p->nchanged - i) * sizeof *p->changed);
    p->nchanged -= i;
    return n;
}

/* ---- queries -------------------------------------------------------------------------------- */

cu_iter cu_query_iter(cu_world *w, const cu_query_desc *q) {
    cu_iter it;
    memset(&it, 0, sizeof it);
    it.world = w;
    int n = 0;
    while (n < CU_QUERY_MAX_TERMS && q->with[n].id) {
        it.tp_[n] = pool_of(w, q->with[n]);
        n++;
    }
    int m = 0;
    while (m < CU_QUERY_MAX_WITHOUT && q->without[m].id) {
        it.wp_[m] = pool_of(w, q->without[m]);
        m++;
    }
    it.nterms_ = n;
    it.nwithout_ = m;
    /* Drive by the smallest set: every match is in it, so it bounds the candidates. */
    for (int t = 1; t < n; t++)
        if (((pool *)it.tp_[t])->count < ((pool *)it.tp_[it.driver_])->count) it.driver_ = t;
    return it;
}

static inline bool excluded(const cu_iter *it, uint32_t idx) {
    for (int k = 0; k < it->nwithout_; k++)
        if (sparse_get(it->wp_[k], idx)) return true;
    return false;
}

bool cu_iter_next(cu_iter *it) {
    if (it->primed_) {
        it->primed_ = false;
        return true;
    }
    if (it->nterms_ == 0) return false;
    const pool *d = it->tp_[it->driver_];
    const int nt = it->nterms_, drv = it->driver_;
    uint32_t n = d->count, i = it->pos_;
    uint32_t rows[CU_QUERY_MAX_TERMS];
    while (i < n) {
        uint32_t idx = cu_entity_index(d->dense[i]);
        bool ok = !excluded(it, idx);
        for (int t = 0; ok && t < nt; t++) {
            if (t == drv) {
                rows[t] = i;
                continue;
            }
            uint32_t r = sparse_get(it->tp_[t], idx);
            if (!r) ok = false;
            else rows[t] = r - 1;
        }
        if (!ok) {
            i++;
            continue;
        }
        /* Extend the run while every term's next row holds the driver's next entity (a
         * sequential read of both dense arrays, no sparse lookup). */
        uint32_t len = 1;
        while (i + len < n) {
            uint64_t next = d->dense[i + len].id;
            bool same = true;
            for (int t = 0; t < nt; t++) {
                if (t == drv) continue;
                const pool *p = it->tp_[t];
                uint32_t r = rows[t] + len;
                if (r >= p->count || p->dense[r].id != next) {
                    same = false;
                    break;
                }
            }
            if (!same || (it->nwithout_ && excluded(it, (uint32_t)(next & 0xffffffffu)))) break;
            len++;
        }
        for (int t = 0; t < nt; t++) it->columns[t] = row_ptr(it->tp_[t], rows[t]);
        it->entities = d->dense + i;
        it->count = (int)len;
        it->pos_ = i + len;
        it->runs_++;
        it->seen_ += len;
        return true;
    }
    it->pos_ = n;
    it->count = 0;
    return false;
}

int cu_query_count(cu_world *w, const cu_query_desc *q) {
    cu_iter it = cu_query_iter(w, q);
    int n = 0;
    while (cu_iter_next(&it)) n += it.count;
    return n;
}

/* Swap two rows of a set (their pages exist: both rows are occupied). */
static void pool_swap_rows(cu_world *w, pool *p, uint32_t a, uint32_t b) {
    if (a == b) return;
    cu_entity ea = p->dense[a], eb = p->dense[b];
    p->dense[a] = eb;
    p->dense[b] = ea;
    if (p->size) {
        char *ra = p->data + (size_t)a * p->size, *rb = p->data + (size_t)b * p->size;
        memcpy(w->scratch, ra, p->size);
        memcpy(ra, rb, p->size);
        memcpy(rb, w->scratch, p->size);
    }
    if (p->track) {
        uint8_t t = p->dirty[a];
        p->dirty[a] = p->dirty[b];
        p->dirty[b] = t;
    }
    sparse_put(p, cu_entity_index(eb), a + 1);
    sparse_put(p, cu_entity_index(ea), b + 1);
}

/* Walk the driver in order; the k-th match is swapped into row k of every term's set. Rows
 * below k already hold earlier matches, so each match's row is >= k and nothing packed moves. */
static int pack_now(cu_world *w, const cu_query_desc *q) {
    cu_iter it = cu_query_iter(w, q);
    if (it.nterms_ == 0) return 0;
    size_t maxsize = 0;
    for (int t = 0; t < it.nterms_; t++)
        if (((pool *)it.tp_[t])->size > maxsize) maxsize = ((pool *)it.tp_[t])->size;
    if (!ensure_scratch(w, maxsize)) {
        CU_ERROR(TAG, "out of memory packing a query");
        return -1;
    }
    pool *d = it.tp_[it.driver_];
    uint32_t k = 0;
    for (uint32_t i = 0; i < d->count; i++) {
        uint32_t idx = cu_entity_index(d->dense[i]);
        bool ok = !excluded(&it, idx);
        for (int t = 0; ok && t < it.nterms_; t++) ok = sparse_get(it.tp_[t], idx) != 0;
        if (!ok) continue;
        for (int t = 0; t < it.nterms_; t++) {
            pool *p = it.tp_[t];
            pool_swap_rows(w, p, sparse_get(p, idx) - 1, k);
        }
        k++;
    }
    return (int)k;
}

int cu_query_pack(cu_world *w, const cu_query_desc *q) {
    CU_CHECK(w->defer_depth == 0, "cu_query_pack while deferred (iteration may be in progress)");
    return pack_now(w, q);
}

/* ---- systems -------------------------------------------------------------------------------- */

const char *cu_system_phase_name(cu_system_phase p) {
    static const char *names[CU_PHASE_COUNT_] = {"load", "update", "bake_dispatch", "blend", "pre_render", "render", "validate"};
    return (unsigned)p < CU_PHASE_COUNT_ ? names[p] : "?";
}

cu_system cu_system_register(cu_world *w, const cu_system_desc *d) {
    CU_CHECK(d && d->fn, "system needs a callback");
    CU_CHECK((unsigned)d->phase < CU_PHASE_COUNT_, "system phase out of range");
    for (int t = 0; t < CU_QUERY_MAX_TERMS && d->query.with[t].id; t++) pool_of(w, d->query.with[t]);
    for (int t = 0; t < CU_QUERY_MAX_WITHOUT && d->query.without[t].id; t++) pool_of(w, d->query.without[t]);
    if (!grow((void **)&w->systems, &w->capsys, (uint64_t)w->nsys + 1, sizeof(sys))) goto oom;
    sys s = {.d = *d};
    s.name = strdup(d->name ? d->name : "system");
    if (!s.name) goto oom;
    s.d.name = s.name;
    w->systems[w->nsys++] = s;
    return (cu_system){w->nsys};
oom:
    CU_ERROR(TAG, "out of memory registering a system");
    return (cu_system){0};
}

static sys *sys_of(const cu_world *w, cu_system s) {
    CU_CHECK(s.id >= 1 && s.id <= w->nsys, "unregistered system id");
    return &w->systems[s.id - 1];
}

void cu_system_set_mode(cu_world *w, cu_system s, cu_system_mode mode) { sys_of(w, s)->d.mode = mode; }
cu_system_stats cu_system_get_stats(const cu_world *w, cu_system s) { return sys_of(w, s)->st; }

cu_system cu_system_lookup(const cu_world *w, const char *name) {
    if (!name) return (cu_system){0};
    for (uint32_t i = 0; i < w->nsys; i++)
        if (!strcmp(w->systems[i].name, name)) return (cu_system){i + 1};
    return (cu_system){0};
}

void cu_world_progress(cu_world *w, double dt) {
    CU_CHECK(w->defer_depth == 0, "cu_world_progress inside a defer scope or a system");
    for (int ph = 0; ph < CU_PHASE_COUNT_; ph++) {
        cu_defer_begin(w);
        /* By index: a system may register another; if that one is in this phase it runs when
         * the loop reaches it, still in registration order. */
        for (uint32_t k = 0; k < w->nsys; k++) {
            if ((int)w->systems[k].d.phase != ph) continue;
            sys s = w->systems[k];
            if (s.d.mode == CU_SYSTEM_DISABLED) {
                w->systems[k].st.skips++;
                continue;
            }
            if (s.d.pack && w->systems[k].want_pack) {
                /* Between systems no iteration is in progress, so moving rows is safe here
                 * even though the phase is deferred (commands name entities, not rows). */
                pack_now(w, &s.d.query);
                w->systems[k].want_pack = false;
                w->systems[k].st.packs++;
            }
            cu_iter it = cu_query_iter(w, &s.d.query);
            it.dt = dt;
            it.user = s.d.user;
            if (s.d.mode == CU_SYSTEM_AUTO && it.nterms_ > 0) {
                if (!cu_iter_next(&it)) {
                    w->systems[k].st.skips++;
                    continue;
                }
                it.primed_ = true; /* the first run found here is handed to the system */
            }
            w->systems[k].st.runs++;
            s.d.fn(&it);
            /* Scattered: fewer than 32 entities per run on average over more than one run. */
            if (s.d.pack && it.runs_ > 1 && it.seen_ < 32u * it.runs_) w->systems[k].want_pack = true;
        }
        cu_defer_end(w);
    }
    w->frame++;
}
