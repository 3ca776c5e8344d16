/* billboard_internal.h — what the files of systems/billboard share: the view cache (one view set
 * per scene cloud) and the module struct. Not a public header.
 */
#ifndef CU_BILLBOARD_INTERNAL_H
#define CU_BILLBOARD_INTERNAL_H

#include "billboard/cloud_runtime.h"
#include "cloud_bake/bake.h"
#include "assets/events.h"
#include "assets/texcache.h"
#include "assets/watch.h"
#include "jobs/jobs.h"
#include "terrain/terrain.h"

enum { SLOT_EMPTY = 0, SLOT_QUEUED, SLOT_READY, SLOT_FAILED };
enum { PREP_NONE = 0, PREP_QUEUED, PREP_READY, PREP_FAILED };

typedef struct cu_view_slot {
    int state;
    int level;        /* what is shown: 0 nothing, 1 the low-resolution preview, 2 full */
    bool busy;        /* a full-resolution job for this slot is in flight */
    uint64_t file_sig;/* size/mtime of the bake-folder PNG it came from (hot reload), 0 = none */
    cu_image img;     /* CPU copy (under and transmittance always; ring views when kept, and
                         always under a finite GPU budget: what an evicted layer is re-uploaded
                         from) */
    /* the GPU layer (ring, under) lives in the module's GPU cache under layer_key(set, slot) */
    bool uploaded;    /* this image was made resident once (a later upload is a re-upload) */
    uint64_t pin_frame, res_frame; /* cu_clouds_quads call that pinned / resolved it */
    uint32_t res_tex; /* the texture resolved in res_frame (0: not resident) */
    bool res_ready;   /* ... and whether it can be drawn yet (gpu.layer_ready) */
    /* time of day (docs/time_of_day.md) */
    cu_v3 lit;        /* the sun direction the shown image was lit with */
    int lpar;         /* GPU cache key parity of the shown image: a relit image goes to the other
                         one, so the old layer stays resident while it fades out */
    bool fading;      /* the image of parity lpar ^ 1 (lit with prev_lit) is fading out */
    double fade_t0;   /* module clock (cu_clouds.time) when the relit image arrived */
    cu_v3 prev_lit;
    cu_job job;       /* the relight job in flight for this slot (busy), to supersede while queued */
    cu_v3 busy_lit;   /* the sun of that job's light */
    uint64_t prev_res_frame; /* cu_clouds_quads call that resolved the fading layer */
    uint32_t prev_tex;
    int tex_w, tex_h; /* size of the stored image (its layer's level 0; mip trimming) */
    bool loading;     /* its bake folder's file is being decoded on a worker (busy; no bake meanwhile) */
} cu_view_slot;

/* One scene cloud's baked views. Slots 0..n-1 ring views, n the under view, n+1 the sun
 * transmittance map. */
typedef struct cu_view_set {
    int scene_index;
    uint32_t uid;              /* stable across reloads that reorder/add/remove sets: job keys and
                                  deliveries name the set by it, not by its index */
    int plan_index;            /* its cloud in d.plan (the scene the plan was made for), -1 = added
                                  by a reload: every product */
    int n;
    cu_view_slot *slots;
    int ready_ring;
    int state;                 /* cu_views_state */
    int prep;                  /* PREP_* */
    int inflight;              /* jobs submitted and not yet delivered */
    cu_cloud_volume *cv;       /* while baking; read by workers, owned here. Once the set is full
                                  its light is freed and its grid kept (cv_lit false): a new sun
                                  relights from it (docs/time_of_day.md) */
    bool cv_lit;               /* cv has a light field, for the sun cv_sun */
    cu_v3 cv_sun;
    int relight;               /* a relight job (new light field from cv's grid) is in flight */
    cu_v3 relight_sun;
    double t_relight;          /* module time of its last relight submit (0: none in a steady motion) */
    bool relight_open;         /* ... whose first relit view has not arrived yet */
    cu_cloud_desc desc;        /* deep copy the workers read */
    cu_bake_settings s;
    double radius;
    uint64_t hash;
    cu_bake_shadow_map sm;     /* the transmittance map's placement (world, about desc.position) */
    bool has_sm;
    uint64_t version;          /* bumped when the under view or the transmittance map changes */
    uint64_t seen_frame;
    /* generations, progressive bake */
    uint32_t gen;              /* bumped by every edit; job keys carry it, stale results are dropped */
    int cv_users;              /* in-flight jobs of this generation that read cv */
    int preview;               /* 0 none, 1 queued, 2 arrived (or not wanted) */
    cu_sun sun;                /* the sun this generation bakes under */
    double t_edit;             /* cu_wall_seconds() of the last edit (bench: edit → preview / full) */
    double t_preview, t_full;  /* cu_wall_seconds() when the preview / full state was reached, 0 = not yet */
    double t_onscreen_full;    /* cu_wall_seconds() of the first cu_clouds_quads since the edit in which every
                                  layer its quads draw (weight > 0; the transmittance map when it
                                  shadows the ground) was at full resolution, 0 = not yet */
    uint64_t dispatch_entity;  /* cu_entity id the dispatch last baked it for (its Blend, centre) */
    uint64_t quad_frame;       /* cu_clouds_quads call that last drew it */
    bool quad_partial;         /* ... and whether one of its quads drew a preview or a substitute */
    /* mip trimming (docs/sky_scale.md §2): metres of the quad per pixel over the quad's size, at
     * least, for its nearest quad of this frame (mip_r, frame mip_frame), and the ratio its layers
     * are trimmed for (mip_ratio; mip_known false: none yet, every level kept) */
    double mip_r, mip_ratio, mip_win_min;
    int mip_win_n;             /* frames in the current window of larger ratios (hysteresis) */
    uint64_t mip_frame;
    bool mip_known, mip_dirty; /* dirty: a layer was stored since the last trim pass */
} cu_view_set;

struct cu_clouds {
    cu_world *world;
    const cu_scene *scene;
    cu_clouds_desc d;
    cu_clouds_components c;
    int shadows;               /* resolved cu_shadow_mode */
    cu_view_set *sets;         /* scene->cloud_count */
    int set_count;
    uint64_t key_base;         /* job keys: key_base | generation << 20 | set uid */
    uint32_t next_uid;         /* next cu_view_set.uid */
    uint64_t frame;
    /* time of day (docs/time_of_day.md) */
    cu_v3 sun;                 /* the true sun (cu_clouds_set_sun; the scene's until then) */
    double relight_cos;        /* relight when a drawn layer's sun is farther than this from sun */
    double fade_time;          /* seconds of a cross-fade */
    double time;               /* module clock: the dt of every progress, summed */
    cu_v3 sun_idle;            /* the aim when the dispatch last went idle */
    /* the sun's motion, estimated from cu_clouds_set_sun over the module clock: relights aim at
     * the sun of the time their views will be drawn (docs/time_of_day.md §4) */
    cu_v3 aim;                 /* the sun relight jobs are lit for and the scheduler measures against */
    bool aiming;               /* aim is ahead of the true sun (else it is the true sun, normalised) */
    cu_v3 sun_prev;            /* the last sample (unit) and its module time */
    double sun_t;
    bool sun_sampled, sun_set;  /* sun_set: cu_clouds_set_sun since the last progress */
    cu_v3 spin_axis;           /* the sun turns about it at spin_rate radians per second */
    double spin_rate, spin_since; /* spin_since: module time the motion became steady */
    int spin_ok;               /* steady samples in a row (0 after a jump or a stop) */
    double lead_lat, lead_period; /* measured: relight submit → first relit view, relight to relight of a set (s) */
    int lead_lat_n, lead_period_n;
    double lead_gap, t_relight_any; /* time between two relight submits of any sets; the last one */
    int lead_gap_n;
    double job_s, frame_dt;    /* run time of a relight item, progress dt (moving averages, s) */
    double idle_cos;           /* cos of a quarter of the relight angle */
    bool fades;                /* some slot is cross-fading */
    int relight_inflight;      /* relight jobs and relit views in flight (the relight scheduler) */
    int relight_fields;        /* ... of which relight and prepare jobs (light fields) */
    uint64_t jobs_moved;       /* jobs submitted + delivered (stall detection) */
    uint64_t dispatch_epoch;   /* sets' states when the dispatch last found nothing to do */
    int dispatch_count;        /* CloudViews count then */
    bool dispatch_idle;
    cu_v3 eye, look;
    bool cull;                 /* view-cone culling (cu_clouds_set_view) */
    double cone_cos, cone_sin; /* half-angle of the cone around the view's diagonal */
    int inflight_cap;
    bool destroying;
    /* staleness, hot reload */
    int stale_inflight;        /* jobs of older generations not delivered yet */
    struct cu_retired_volume { cu_cloud_volume *cv; int refs; } *retired;
    int retired_count, retired_cap;
    cu_scene *owned_scene;     /* after a reload: the module's own copy (m->scene points to it) */
    struct cu_watch *watch;
    uint32_t scene_item, bake_items[64];
    uint64_t bake_dirs_seen[64];  /* hashes of the watched bake folders (index as bake_items) */
    int bake_item_count;
    char *scene_path, *bake_dir;
    bool in_edit;
    uint64_t added_id;         /* observer: the entity whose Cloud was just added (not an edit) */
    int added_stage;
    cu_clouds_stats stats;
    /* quads */
    cu_cloud_quad *quads;
    struct quad_item {
        uint32_t key;                 /* sorts far first (see cu_clouds_quads) */
        const cu_blend_c *b;
        const cu_billboard_c *q;
        const cu_view_set *vs;
    } *items, *items_tmp;
    int quad_cap;
    uint64_t quad_frame;       /* cu_clouds_quads calls */
    /* GPU cache of the layer textures (engine/assets/texcache.h): NULL without gpu.layer_make */
    cu_gpu_cache *gcache;
    uint64_t gpu_max_bytes;    /* most bytes resident after an upload */
    bool gbounded;             /* a finite budget (d.gpu_budget_bytes): ring images are kept on
                                  the CPU so evicted layers can be uploaded again */
    /* mip trimming (docs/sky_scale.md §2): the frame's height in pixels (cu_clouds_set_frame_height),
     * tan of half the vertical fov and the largest angle off the view axis of the last
     * cu_clouds_set_view; trimming needs all three and gpu.layer_remake */
    int view_h;
    double tan_half, theta_max;
    /* what a worker prepared for the image being stored now (gpu.layer_prepare): the next
     * layer upload from that image takes it (cu_clouds_slot_store_prepared) */
    void *next_prepared;
    const cu_image *next_prepared_img;
    /* shadows */
    bool has_ground;
    cu_heightfield hf;
    float *lit;
    int lit_w, lit_h, lit_cap;
    double lit_origin[2], lit_extent[2];
    uint32_t shadow_tex;
    int shadow_tex_w, shadow_tex_h;
    uint64_t shadow_version, shadow_key;
    bool shadow_valid;
    struct cu_shadow_build *sbuild; /* the rebuild in progress (shadow.c), NULL until the first */
};

/* shadow.c */
void cu_clouds_shadow_register(cu_clouds *m);
void cu_clouds_shadow_free(cu_clouds *m);
/* The factor of one caster (cloud c of set vs) at ground point p (see cu_clouds_shadow_at). */
double cu_clouds_caster_factor(const cu_clouds *m, const cu_view_set *vs, const cu_cloud_c *c, cu_v3 p);
/* Its ground footprint, (min x, min z, max x, max z); false when it casts nothing yet. */
bool cu_clouds_caster_footprint(const cu_clouds *m, const cu_view_set *vs, const cu_cloud_c *c, double out[4]);

/* cloud_module.c */
/* The bake settings of scene cloud i of sc under the module's overrides. */
cu_bake_settings cu_clouds_settings_for(const cu_clouds *m, const cu_scene *sc, int i);
/* A fresh set for cloud i of sc (nothing baked); the caller sets vs->plan_index first. */
bool cu_clouds_set_init(cu_clouds *m, cu_view_set *vs, const cu_scene *sc, int i);
/* The set of a CloudViews handle (index + 1), NULL when there is none. */
cu_view_set *cu_clouds_set_of(const cu_clouds *m, uint32_t set);
/* The set's state (and preview/full times) from its slots. */
void cu_clouds_set_refresh(cu_view_set *vs);

/* cloud_plan.c */
/* The products (CU_PLAN_* bits) the plan wants of set i; every product without a plan. */
unsigned cu_clouds_planned(const cu_clouds *m, int i);
/* The set whose entity shows cloud i (i, or the source of a plan share), -1: none. */
int cu_clouds_plan_shown_by(const cu_clouds *m, int i);
/* Pixels per side of set vs's ring and under views / of its transmittance map under the plan. */
int cu_clouds_plan_view_res(const cu_clouds *m, const cu_view_set *vs);
int cu_clouds_plan_trans_res(const cu_clouds *m, const cu_view_set *vs);
/* Whether slot k (0..n-1 ring, n under, n+1 transmittance) of set vs is planned. */
bool cu_clouds_slot_planned(const cu_clouds *m, const cu_view_set *vs, int k);
/* With a plan, the set is full once its planned products are. */
void cu_clouds_plan_refresh(const cu_clouds *m, cu_view_set *vs);
/* Before set i is edited: end every plan share it takes part in. */
void cu_clouds_plan_unshare_all(cu_clouds *m, int i, bool content);

/* cloud_gpu_cache.c */
/* The GPU cache key of slot k of set vs (its shown image: parity lpar; lpar ^ 1 the fading one). */
cu_view_key cu_clouds_layer_key(const cu_view_set *vs, int k);
cu_view_key cu_clouds_layer_key_parity(const cu_view_set *vs, int k, int parity);
/* Make m->gcache from m->d (gpu callbacks, budget); false when it cannot be made. */
bool cu_clouds_gpu_cache_make(cu_clouds *m);
/* The texture of slot k for the cu_clouds_quads call qf (0: none); *ready: drawable now. */
uint32_t cu_clouds_layer_tex(cu_clouds *m, cu_view_set *vs, int k, uint64_t qf, bool *ready);
/* Store a finished image into slot k of set vs (main thread): texture, CPU copy, state. */
void cu_clouds_slot_store(cu_clouds *m, cu_view_set *vs, int k, cu_image *img);
/* The same for a relit image of a slot already shown: the old layer stays and fades out over
 * m->fade_time (cu_clouds_quads draws both); lit = the new image's sun. */
void cu_clouds_slot_store_relit(cu_clouds *m, cu_view_set *vs, int k, cu_image *img, cu_v3 lit);
/* The same two with what a worker prepared for img (gpu.layer_prepare; taken, may be NULL). */
void cu_clouds_slot_store_prepared(cu_clouds *m, cu_view_set *vs, int k, cu_image *img, void *prepared);
void cu_clouds_slot_store_relit_prepared(cu_clouds *m, cu_view_set *vs, int k, cu_image *img, cu_v3 lit, void *prepared);
/* End slot k's cross-fade: the old layer is released. */
void cu_clouds_slot_fade_end(cu_clouds *m, cu_view_set *vs, int k);
/* Mip trimming (docs/sky_scale.md §2): whether it is on for this frame; the set's ratio for the
 * frame (mip_r of its nearest quad) → its trimmed ratio, with hysteresis, and every resident layer
 * of the set remade to the levels that ratio samples. */
bool cu_clouds_trim_on(const cu_clouds *m);
void cu_clouds_trim_set(cu_clouds *m, cu_view_set *vs);
/* The first level slot k keeps at ratio r (0: every level). */
int cu_clouds_trim_first(const cu_view_slot *sl, double r);

/* cloud_bake_jobs.c */
/* Decode the bake folder's file `path` for slot k of set si on a worker (and prepare its layer,
 * gpu.layer_prepare), stored when cu_jobs_dowork delivers it; the set bakes nothing while one of
 * its files is loading, and a file that cannot be read leaves its slot to be baked. sig: the
 * file's size/mtime (hot reload). False when it could not be submitted. */
bool cu_clouds_load_submit(cu_clouds *m, int si, int k, const char *path, uint64_t sig);
/* Unload and free a volume no job reads any more: on a bake worker when the job system runs (its
 * tens of MB would otherwise be given back inside the caller's frame: docs/time_of_day.md §5),
 * else at once. */
void cu_clouds_volume_free(cu_cloud_volume *cv);
/* The job key of set vs's current generation (cu_jobs_cancel_key). */
uint64_t cu_clouds_set_key(const cu_clouds *m, const cu_view_set *vs);
/* The bake-dispatch system (CU_ON_BAKE_DISPATCH). */
void cu_clouds_dispatch_run(cu_iter *it);

/* cloud_blend_weights.c: the blend system (CU_ON_BLEND). */
void cu_clouds_weights_run(cu_iter *it);

/* cloud_quads.c */
/* The slot the ground shadow map is made of when one is drawn, -1: none. */
int cu_clouds_shadow_slot(const cu_clouds *m, const cu_view_set *vs);

/* cloud_reload.c */
/* The set's volume leaves it: freed now, or retired until the jobs still reading it are delivered. */
void cu_clouds_retire_volume(cu_clouds *m, cu_view_set *vs);
/* Bump set si's generation: its jobs cancelled, its views dropped, baked again. */
void cu_clouds_set_invalidate(cu_clouds *m, int si, const char *why);
/* The observer of the Cloud component: a new height is an edit. */
void cu_clouds_observe_cloud(cu_world *w, cu_entity e, cu_component c, uint32_t event, const void *value, void *user);

/* cloud_manifest.c (hot reload) */
/* Re-read the PNGs of matching clouds whose size/mtime changed since they were loaded (views
 * that came from this folder, or any view of a matching cloud not baked in this run); *swapped =
 * views re-uploaded. */
cu_status cu_clouds_manifest_refresh(cu_clouds *m, const char *dir, int *swapped, cu_error *err);
/* Add watches for the folders of the manifest's files (one level below dir). */
cu_status cu_clouds_manifest_watch_subdirs(cu_clouds *m, const char *dir, cu_error *err);

#endif
