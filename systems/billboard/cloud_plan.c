/* cloud_plan.c — what the bake plan (cu_clouds_desc.plan, systems/plan; docs/plan.md) asks of each
 * view set: which products it bakes, at which resolution, and which clouds it shows with another
 * cloud's set; and how an edit ends such a share. Without a plan every set bakes every product at
 * the settings' resolution and shows only its own cloud.
 */
#include <math.h>
#include <stdbool.h>

#include "billboard/billboard_internal.h"
#include "plan/plan.h"
#include "core/util.h"

/* The plan's entry of set vs (NULL: no plan, or a cloud added since the plan was made). */
static const cu_plan_cloud *plan_entry_of(const cu_clouds *m, const cu_view_set *vs) {
    const cu_plan *p = m->d.plan;
    int pi = vs->plan_index;
    return p && pi >= 0 && pi < p->cloud_count ? &p->clouds[pi] : NULL;
}

static const cu_plan_cloud *plan_entry(const cu_clouds *m, int i) {
    return i >= 0 && i < m->set_count ? plan_entry_of(m, &m->sets[i]) : NULL;
}

/* Whether the plan shows cloud i with another cloud's set: the same images (content hash) with
 * ring_phi0 = 0, i.e. an instance moved in x/z only. A share with a rotated ring (Δyaw ≠ 0 under
 * a zenith sun) would need the ring, the under view and the map rotated per instance, which the
 * Cloud component cannot say: such a cloud bakes its own set here. */
static bool plan_follows_share(const cu_plan_cloud *pc, int self) {
    return pc && pc->source >= 0 && pc->source != self && fmod(pc->ring_phi0, 360.0) == 0;
}

/* The products the plan wants of set i (CU_PLAN_* bits; every product without a plan): 0 for a
 * cloud that is not drawn and casts no visible shadow, and for one shown with another's set. */
unsigned cu_clouds_planned(const cu_clouds *m, int i) {
    if (!m->d.plan) return CU_PLAN_ALL;
    /* a reload may reorder, add or remove clouds: the plan names the clouds of the scene it was
     * made for (plan_index); a cloud added since has no plan entry and gets every product */
    if (i < 0 || i >= m->set_count || m->sets[i].plan_index < 0) return CU_PLAN_ALL;
    const cu_plan_cloud *pc = plan_entry(m, i);
    if (!pc || plan_follows_share(pc, m->sets[i].plan_index)) return 0;
    return pc->products & CU_PLAN_ALL;
}

/* The set whose entity shows cloud i (i itself, or the plan's source of a shared set), -1: none. */
int cu_clouds_plan_shown_by(const cu_clouds *m, int i) {
    const cu_plan_cloud *pc = plan_entry(m, i);
    if (plan_follows_share(pc, m->sets[i].plan_index)) {
        for (int k = 0; k < m->set_count; k++)
            if (m->sets[k].plan_index == pc->source) return cu_clouds_planned(m, k) ? k : -1;
        return -1;
    }
    return cu_clouds_planned(m, i) ? i : -1;
}

/* Pixels per side of set vs's ring and under views: the plan's (reduced) resolution, never above
 * the settings'. The views are still cast on the settings' grid and box-averaged
 * (cu_bake_view_reduce), so a reduced view is a mip level of the full one (docs/plan.md). */
int cu_clouds_plan_view_res(const cu_clouds *m, const cu_view_set *vs) {
    const cu_plan_cloud *pc = plan_entry_of(m, vs);
    int r = vs->s.resolution;
    return pc && pc->resolution > 0 && pc->resolution < r ? pc->resolution : r;
}

/* Pixels per side of set vs's transmittance map (the plan's own resolution for it). */
int cu_clouds_plan_trans_res(const cu_clouds *m, const cu_view_set *vs) {
    const cu_plan_cloud *pc = plan_entry_of(m, vs);
    return pc && pc->trans_resolution > 0 ? pc->trans_resolution : vs->s.resolution;
}

/* Whether slot k (0..n-1 ring, n under, n+1 transmittance) of set si is planned. */
bool cu_clouds_slot_planned(const cu_clouds *m, const cu_view_set *vs, int k) {
    unsigned pr = cu_clouds_planned(m, vs->scene_index);
    return k < vs->n ? (pr & CU_PLAN_RING) != 0 : k == vs->n ? (pr & CU_PLAN_UNDER) != 0 : (pr & CU_PLAN_TRANS) != 0;
}

/* cu_clouds_set_refresh asks for every product; with a plan a set is full once its planned
 * products are (a set with none is full from the start: nothing to wait for). */
void cu_clouds_plan_refresh(const cu_clouds *m, cu_view_set *vs) {
    if (!m->d.plan || !vs->slots || vs->prep == PREP_FAILED) return;
    for (int k = 0; k < vs->n + 2; k++)
        if (cu_clouds_slot_planned(m, vs, k) && !(vs->slots[k].state == SLOT_READY && vs->slots[k].level >= 2)) return;
    vs->state = CU_VIEWS_FULL;
    double now = cu_wall_seconds();
    if (vs->t_preview == 0) vs->t_preview = now;
    if (vs->t_full == 0) vs->t_full = now;
}

/* Set j stops following its plan share (the plan showed it with set k's images, cu_clouds_spawn
 * gave it an entity of set k at its own position): it leaves the plan (plan_index -1: every
 * product, like a cloud added since) and that entity shows set j again. Why: after an edit of j or
 * of k the two are no longer the same images, and a set without an entity is never dispatched —
 * the edit of a shared copy stayed pending for ever and the copy kept the original's picture, an
 * edit of the original changed the copy's too. */
static void plan_unshare(cu_clouds *m, int j, int k) {
    cu_view_set *vs = &m->sets[j];
    vs->plan_index = -1;
    m->in_edit = true;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views}});
    while (cu_iter_next(&it)) {
        cu_cloud_c *c = cu_iter_column(&it, 0);
        cu_cloud_views_c *v = cu_iter_column(&it, 1);
        for (int e = 0; e < it.count; e++) {
            if (c[e].scene_index != k || c[e].center[0] != vs->desc.position[0] || c[e].center[2] != vs->desc.position[2])
                continue;
            c[e].scene_index = j;
            v[e].set = (uint32_t)(j + 1);
            cu_modified(m->world, it.entities[e], m->c.cloud);
        }
    }
    m->in_edit = false;
}

/* Before set i is edited: end every plan share it takes part in (plan_unshare). When its images
 * change (content), a copy that followed i is baked on its own from now on (it keeps the old
 * content, i gets the new); a mere move of i leaves its copies as they are (their entities stand
 * at their own positions, which sync_entities does not touch). */
void cu_clouds_plan_unshare_all(cu_clouds *m, int i, bool content) {
    if (!m->d.plan) return;
    const cu_plan_cloud *pc = plan_entry(m, i);
    if (plan_follows_share(pc, m->sets[i].plan_index)) {
        int k = cu_clouds_plan_shown_by(m, i);
        if (k >= 0 && k != i) plan_unshare(m, i, k);
        else m->sets[i].plan_index = -1;
        /* nothing was planned, so it was FULL from the start: PENDING now, dispatch bakes it */
        cu_clouds_set_refresh(&m->sets[i]);
    }
    int pi = m->sets[i].plan_index;
    if (pi < 0 || !content) return;
    for (int j = 0; j < m->set_count; j++) {
        if (j == i) continue;
        const cu_plan_cloud *pj = plan_entry(m, j);
        if (!plan_follows_share(pj, m->sets[j].plan_index) || pj->source != pi) continue;
        plan_unshare(m, j, i);
        cu_clouds_set_invalidate(m, j, "unshared"); /* never baked (no products): now it is */
    }
}
