/* editor.h — the cloud editor's core (docs/editor.md): a document, undoable edit commands, picking,
 * save and hot reload. No GL here: everything in this header runs headless and is what the tests
 * drive; app/cmd_edit.c puts a GLFW window, the run-time renderer and a panel around it.
 *
 * Document (cu_edoc): the edited cu_scene, the selection (cloud names), the undo/redo stack and
 * the baseline (the scene as it is on disk: last load, save or reload). dirty = the scene differs
 * from the baseline (reflection equality), so undoing back to the saved state is clean again.
 *
 * Commands (edit_ops.c) store whole before/after copies of the clouds they touch, addressed by
 * *name* (names are unique in a scene, docs/scene.md "Rules"), plus the index for structural changes (delete
 * remembers where the cloud was, so undo restores the exact order and cu_scene_to_json is byte
 * for byte the original). Scene-wide edits (sun, scene bake settings, any scene field) store the
 * scene's global part (everything except the clouds). Because commands address clouds by name,
 * entries that touch one cloud can be dropped from the middle of the history without breaking
 * the others: that is how a hot reload keeps the history of the clouds it did not change
 * (cu_edoc_reload: diff by name against the baseline, take the file's version of what changed on
 * disk, keep the editor's unsaved edits to the rest, drop history entries of changed clouds only).
 *
 * Interactive edits (a mouse drag) are a transaction: cu_edoc_begin snapshots the selection,
 * live calls (cu_edoc_live_*) change the scene without a command, cu_edoc_commit makes one
 * command of the whole gesture (or none if nothing changed); cu_edoc_cancel restores.
 *
 * Every change bumps `revision` and records in `changed` which clouds need their bake redone
 * (ellipsoids, yaw, optical fields) versus only moved (position: no rebake); the window drains
 * these (cu_edoc_drain_changes) once per frame.
 */
#ifndef CU_EDITOR_H
#define CU_EDITOR_H

#include <stdbool.h>
#include <stdint.h>

#include "core/log.h"
#include "scene/scene.h"

#define CU_EDOC_MAX_SELECT 256

typedef enum cu_edcmd_kind {
    CU_EDCMD_MODIFY = 0, /* clouds replaced (by name) */
    CU_EDCMD_INSERT,     /* clouds appended (duplicate, add) */
    CU_EDCMD_DELETE,     /* clouds removed (indices ascending) */
    CU_EDCMD_GLOBAL,     /* the scene outside the clouds (sun, bake, terrain, ...) */
    CU_EDCMD_SCENE,      /* the whole scene (cloud fields: gbefore/gafter are deep copies) */
} cu_edcmd_kind;

typedef struct cu_edcmd {
    cu_edcmd_kind kind;
    char label[64];
    uint64_t serial;
    int n;                   /* clouds touched */
    int *index;              /* DELETE: original indices (ascending) */
    cu_cloud_desc *before;   /* MODIFY, DELETE */
    cu_cloud_desc *after;    /* MODIFY, INSERT */
    cu_scene gbefore, gafter;/* GLOBAL: clouds = NULL, cloud_count = 0, fields = NULL; SCENE: deep copies */
} cu_edcmd;

typedef struct cu_edoc {
    cu_scene scene;
    cu_scene baseline;       /* what the file holds (last load/save/reload) */
    char path[1024];         /* "" = not saved yet */
    /* selection: names of selected clouds (order of selection) */
    char (*sel)[CU_NAME_MAX];
    int sel_count;
    /* history: cmds[0..top) are done, cmds[top..count) can be redone */
    cu_edcmd *cmds;
    int cmd_count, cmd_top, cmd_cap;
    uint64_t next_serial;
    uint64_t revision;       /* bumped by every change to the scene */
    bool dirty;
    /* transaction */
    bool in_tx;
    int tx_n;
    cu_cloud_desc *tx_before;
    /* per-cloud change notes for the renderer (names): rebake or moved */
    char (*chg)[CU_NAME_MAX];
    uint8_t *chg_rebake;
    int chg_count, chg_cap;
    bool chg_global;         /* sun/bake settings changed: everything rebakes */
    bool chg_structure;      /* clouds added/removed/reordered */
} cu_edoc;

/* Cloud fields (field_ops.c; docs/editor.md "Cloud fields"): a field is one item, edited as a
 * whole; every edit re-expands it (cu_scene_fields_expand) and is one undoable command.
 * cu_edoc_field_set sets a numeric key of fields[k] ("count", "seed", "heights", "yaws",
 * "coverage", "altitude", "area.min", ...; elem = its scalar) and is refused (false, the scene
 * unchanged) when the field would not expand; cu_edoc_field_move moves its area by dx, dz;
 * cu_edoc_field_break replaces the field by the clouds it made (they become the file's clouds, the
 * field and its inline templates go). */
int cu_edoc_field_find(const cu_edoc *d, const char *name); /* index or -1 */
int cu_edoc_field_of(const cu_edoc *d, int cloud);           /* field index of a cloud, or -1 */
bool cu_edoc_field_set(cu_edoc *d, int k, const char *path, int elem, double value);
bool cu_edoc_field_move(cu_edoc *d, int k, double dx, double dz);
bool cu_edoc_field_break(cu_edoc *d, int k);
/* edit_ops.c: push a SCENE command: *before (a deep copy the command takes) → the scene now. */
bool cu_edoc__push_scene(cu_edoc *d, const char *label, cu_scene *before);

/* Open a document on a loaded scene (the document takes ownership of *s: do not free it).
 * path may be NULL. Release with cu_edoc_free. */
void cu_edoc_init(cu_edoc *d, cu_scene *s, const char *path);
cu_status cu_edoc_open(cu_edoc *d, const char *path, cu_error *err); /* NULL/"default": embedded */
void cu_edoc_free(cu_edoc *d);

/* ---- queries ---- */
int cu_edoc_find(const cu_edoc *d, const char *name);   /* index or -1 */
bool cu_edoc_is_selected(const cu_edoc *d, const char *name);
int cu_edoc_selected_index(const cu_edoc *d, int k);     /* index of the k-th selected cloud */
bool cu_edoc_can_undo(const cu_edoc *d);
bool cu_edoc_can_redo(const cu_edoc *d);
const char *cu_edoc_undo_label(const cu_edoc *d);        /* NULL when nothing to undo */
/* Selection centre (mean of positions); false when nothing is selected. */
bool cu_edoc_selection_center(const cu_edoc *d, double out[3]);
/* Bounding radius of cloud i about its position (ellipsoid extents, yaw-independent). */
double cu_edoc_cloud_radius(const cu_edoc *d, int i);

/* ---- selection (not undoable, never makes the document dirty) ---- */
void cu_edoc_select_clear(cu_edoc *d);
void cu_edoc_select(cu_edoc *d, int index, bool add);   /* add=false: only this one */
void cu_edoc_select_toggle(cu_edoc *d, int index);
void cu_edoc_select_all(cu_edoc *d);

/* ---- picking (pick.c) ---- */
/* Nearest cloud whose ellipsoids (yawed about the cloud's y axis) the ray o + t·dir (t > 0)
 * hits; -1 when none. *t_hit gets the distance along dir (dir need not be unit). */
int cu_edoc_pick(const cu_edoc *d, const double o[3], const double dir[3], double *t_hit);
/* Ray against one ellipsoid of cloud i: t or -1. */
double cu_edoc_ray_ellipsoid(const cu_cloud_desc *c, int k, const double o[3], const double dir[3]);
/* Ray against the horizontal plane y = h: t or -1. */
double cu_ray_plane_y(const double o[3], const double dir[3], double h);

/* ---- edit operations on the selection (edit_ops.c); each is one undoable command ---- */
bool cu_edoc_translate(cu_edoc *d, double dx, double dy, double dz);  /* ground move: dy = 0 */
bool cu_edoc_set_height(cu_edoc *d, double y);                          /* every selected y = y */
bool cu_edoc_rotate(cu_edoc *d, double degrees);   /* yaw += deg; positions about the centre */
bool cu_edoc_scale(cu_edoc *d, double factor);     /* ellipsoid centres and radii × factor */
bool cu_edoc_duplicate(cu_edoc *d, const double offset[3]); /* copies become the selection */
bool cu_edoc_delete(cu_edoc *d);
/* Add a copy of tmpl at position (name made unique from tmpl->name); it becomes the selection.
 * tmpl NULL: the built-in template (cu_edoc_template). */
bool cu_edoc_add(cu_edoc *d, const cu_cloud_desc *tmpl, const double position[3]);
const cu_cloud_desc *cu_edoc_template(void);
/* Ellipsoids of cloud i. */
bool cu_edoc_ellipsoid_add(cu_edoc *d, int i, const cu_ellipsoid *e);
bool cu_edoc_ellipsoid_remove(cu_edoc *d, int i, int k);  /* refuses to remove the last one */
bool cu_edoc_ellipsoid_set(cu_edoc *d, int i, int k, const double center[3], const double radii[3]);
/* One scalar of ellipsoid k by its cu_type_ellipsoid field name ("center", "radii", ...), range
 * checked (false + logged EDIT when refused; false without a command when unchanged). */
bool cu_edoc_ellipsoid_set_field(cu_edoc *d, int i, int k, const char *name, int elem, double value);
/* Any reflected numeric/bool/enum field by dotted path: cloud i ("extinction", "albedo",
 * "phase.g", "bake.views", "yaw", "position") or, with i = -1, the scene ("sun.direction",
 * "bake.resolution", "shadows", ...). Values outside the field's range are refused (false, logged
 * EDIT). Setting a field of a cloud's optional "bake"/"phase" starts the override from the values
 * it inherits. elem: which scalar of a vector field. */
bool cu_edoc_set_field(cu_edoc *d, int i, const char *path, int elem, double value);
bool cu_edoc_get_field(const cu_edoc *d, int i, const char *path, int elem, double *out);
/* Sun direction (normalised; refuses zero or below-horizon-by-more-than-90° nonsense: any
 * nonzero vector is accepted). */
bool cu_edoc_set_sun(cu_edoc *d, const double dir[3]);
/* The time of day (docs/time_of_day.md): the scene's sun.time becomes {hours wrapped into [0, 24),
 * latitude, day} and the direction follows it (systems/solar), one undoable command. A direction set
 * with cu_edoc_set_sun drops the time. False for a latitude or day out of range. */
bool cu_edoc_set_sun_time(cu_edoc *d, double hours, double latitude, int day);
/* The scene's time of day, or where a time control starts when it has none: the default latitude
 * and day of sun.time (45°, 172) at the minute whose sun is nearest the scene's direction. */
cu_sun_time cu_edoc_sun_time(const cu_edoc *d);
/* ± minutes on the time of day (the [ and ] keys, the panel's time row). */
bool cu_edoc_step_sun_time(cu_edoc *d, double minutes);

/* ---- transactions (drags) ---- */
bool cu_edoc_begin(cu_edoc *d);                    /* snapshot the selection */
void cu_edoc_live_translate(cu_edoc *d, double dx, double dy, double dz); /* from the snapshot */
void cu_edoc_live_rotate(cu_edoc *d, double degrees);
void cu_edoc_live_scale(cu_edoc *d, double factor);
bool cu_edoc_commit(cu_edoc *d, const char *label); /* true when a command was pushed */
void cu_edoc_cancel(cu_edoc *d);

/* ---- history ---- */
bool cu_edoc_undo(cu_edoc *d);
bool cu_edoc_redo(cu_edoc *d);

/* ---- files ---- */
/* Save atomically (cu_scene_save_file) to path (NULL: the document's path); the baseline
 * becomes the scene and dirty clears. */
cu_status cu_edoc_save(cu_edoc *d, const char *path, cu_error *err);
/* Hot reload: the file changed outside the editor. Clouds that changed on disk (by name, against
 * the baseline) take the file's version (added/removed likewise), the scene's globals likewise;
 * the editor's unsaved edits to other clouds stay. History entries touching a changed cloud (or
 * the globals, when they changed) are dropped; the rest stay undoable. *changed_out: how many
 * clouds changed on disk (NULL ok), *dropped_out: history entries dropped. A file that does not
 * parse leaves everything as it was and returns its status (the watcher retries). */
cu_status cu_edoc_reload(cu_edoc *d, int *changed_out, int *dropped_out, cu_error *err);
cu_status cu_edoc_reload_scene(cu_edoc *d, cu_scene *fresh, int *changed_out, int *dropped_out); /* takes fresh */

/* ---- change notes for the renderer ---- */
typedef struct cu_edoc_change { char name[CU_NAME_MAX]; bool rebake; } cu_edoc_change;
/* Copies up to max notes, clears them; *global / *structure report the scene-wide flags. */
int cu_edoc_drain_changes(cu_edoc *d, cu_edoc_change *out, int max, bool *global, bool *structure);

/* internal, shared by the editor files */
void cu_edoc__note(cu_edoc *d, const char *name, bool rebake);
void cu_edoc__update_dirty(cu_edoc *d);

#endif
