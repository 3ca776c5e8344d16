/* field_ops.c — cloud fields in the editor (docs/editor.md "Cloud fields"): a field is one item.
 * Its keys are edited as a whole (count, seed, heights, area, ...) and it can be moved; every
 * edit re-expands the field through the scene's one expansion (cu_scene_fields_expand) and is one
 * SCENE command (whole-scene copies: undo restores the field and the clouds it made exactly). A
 * field can also be broken up: its clouds become the file's own clouds and the field goes. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/log.h"
#include "editor/editor.h"

int cu_edoc_field_find(const cu_edoc *d, const char *name) {
    for (int k = 0; k < d->scene.field_count; k++)
        if (!strcmp(d->scene.fields[k].name, name)) return k;
    return -1;
}

int cu_edoc_field_of(const cu_edoc *d, int cloud) {
    if (cloud < 0 || cloud >= d->scene.cloud_count) return -1;
    return d->scene.clouds[cloud].field - 1;
}

/* Re-expand after an edit already made to d->scene; on a refusal put `before` back. Takes before. */
static bool finish(cu_edoc *d, cu_scene *before, const char *label) {
    int bad, sub;
    char msg[300];
    if (cu_scene_fields_expand(&d->scene, &bad, &sub, msg, sizeof msg)) {
        CU_WARN("EDIT", "%s refused: %s", label, msg);
        char path[sizeof d->scene.path];
        memcpy(path, d->scene.path, sizeof path);
        cu_scene_free(&d->scene);
        d->scene = *before;
        memcpy(d->scene.path, path, sizeof path);
        return false;
    }
    return cu_edoc__push_scene(d, label, before);
}

static bool snapshot(cu_edoc *d, cu_scene *before) {
    if (d->in_tx) cu_edoc_cancel(d);
    return cu_reflect_copy(&cu_type_scene, before, &d->scene);
}

bool cu_edoc_field_set(cu_edoc *d, int k, const char *path, int elem, double value) {
    if (k < 0 || k >= d->scene.field_count) return false;
    void *holder = NULL;
    const cu_field *f = cu_reflect_path(&cu_type_cloud_field, &d->scene.fields[k], path, &holder, NULL, NULL);
    double old;
    if (!f || !cu_reflect_get_number(f, holder, elem, &old)) return false;
    if (!cu_reflect_in_range(f, value) || old == value) return false;
    cu_scene before;
    if (!snapshot(d, &before)) return false;
    /* the snapshot may have moved nothing, but look the field up again to be safe */
    f = cu_reflect_path(&cu_type_cloud_field, &d->scene.fields[k], path, &holder, NULL, NULL);
    cu_reflect_set_number(f, holder, elem, value);
    char label[64];
    snprintf(label, sizeof label, "field %.20s %.24s", d->scene.fields[k].name, path);
    return finish(d, &before, label);
}

bool cu_edoc_field_move(cu_edoc *d, int k, double dx, double dz) {
    if (k < 0 || k >= d->scene.field_count || (dx == 0 && dz == 0)) return false;
    cu_scene before;
    if (!snapshot(d, &before)) return false;
    cu_field_area *a = &d->scene.fields[k].area;
    a->min[0] += dx;
    a->max[0] += dx;
    a->min[1] += dz;
    a->max[1] += dz;
    char label[64];
    snprintf(label, sizeof label, "move field %.40s", d->scene.fields[k].name);
    return finish(d, &before, label);
}

bool cu_edoc_field_break(cu_edoc *d, int k) {
    if (k < 0 || k >= d->scene.field_count) return false;
    cu_scene before;
    if (!snapshot(d, &before)) return false;
    cu_scene *s = &d->scene;
    for (int i = 0; i < s->cloud_count; i++) {
        if (s->clouds[i].field == k + 1) s->clouds[i].field = 0;
        else if (s->clouds[i].field > k + 1) s->clouds[i].field--;
    }
    char label[64];
    snprintf(label, sizeof label, "break up field %.40s", s->fields[k].name);
    cu_reflect_free(&cu_type_cloud_field, &s->fields[k]);
    memmove(&s->fields[k], &s->fields[k + 1], sizeof *s->fields * (size_t)(s->field_count - k - 1));
    s->field_count--;
    return finish(d, &before, label);
}
