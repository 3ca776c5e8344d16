/* scene_io.c — scene files: load, validation and canonical save (docs/contract.md §7, docs/scene.md), through engine/doc.
 *
 * The generic work (positions, the reflection-driven walk, unknown-key warnings, canonical save)
 * is engine/doc's; what is the scene's is here and in scene_check.c: the size limit, the version
 * checked before anything else, the wording of syntax errors (docs/scene.md), and the hooks that
 * carry the inheritance rules (a cloud's "bake" starts from the scene's, its "phase" from its
 * bake's) and the rules across fields.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "core/log.h"
#include "core/util.h"
#include "doc/doc.h"
#include "scene/scene.h"
#include "scene/scene_internal.h"

static void hook_element_defaults(void *user, const cu_type *t, void *el) { cu_scene_element_defaults(user, t, el); }
static void hook_before_field(void *user, const cu_type *t, void *obj, const cu_field *f) {
    cu_scene_before_field(user, t, obj, f);
}
static void hook_validate(void *user, const cu_doc_check *c, const cu_type *t, void *obj) {
    (void)user;
    cu_scene_validate(c, t, obj);
}
static const void *hook_field_base(void *user, const cu_type *t, const void *obj, const cu_field *f) {
    return cu_scene_field_base(user, t, obj, f);
}

static cu_doc_hooks scene_hooks(const cu_scene *s) {
    return (cu_doc_hooks){.user = (void *)s,
                          .element_defaults = hook_element_defaults,
                          .before_field = hook_before_field,
                          .validate = hook_validate,
                          .field_base = hook_field_base,
                          .warn_tag = "SCENE"};
}

/* A parse failure in the words of docs/scene.md. */
static cu_status parse_error(const cu_doc *doc, const cu_doc_problem *pe, const char *name, cu_error *err) {
    char where[400];
    cu_doc_where_off(doc, pe->off, where, sizeof where);
    switch (pe->kind) {
    case CU_DOC_TOO_DEEP:
        cu_error_set(err, CU_EXIT_INPUT, "%s: nesting deeper than %d levels", where, CU_MAX_JSON_DEPTH);
        return CU_EXIT_INPUT;
    case CU_DOC_TRAILING:
        cu_error_set(err, CU_EXIT_INPUT, "%s: JSON syntax error: text after the end of the scene", where);
        return CU_EXIT_INPUT;
    case CU_DOC_SYNTAX:
        if (pe->off >= doc->len)
            cu_error_set(err, CU_EXIT_INPUT, "%s: JSON syntax error: unexpected end of file", where);
        else
            cu_error_set(err, CU_EXIT_INPUT, "%s: JSON syntax error near '%.*s'", where,
                         (int)(doc->len - pe->off < 12 ? doc->len - pe->off : 12), doc->text + pe->off);
        return CU_EXIT_INPUT;
    default:
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", name);
        return CU_EXIT_IO;
    }
}

static cu_status load_text(cu_scene *s, const char *text, size_t len, const char *name, cu_error *err) {
    cu_error_clear(err);
    memset(s, 0, sizeof *s);
    if (len > CU_MAX_SCENE_BYTES) {
        cu_error_set(err, CU_EXIT_INPUT, "%s:1:1: scene is %zu bytes, larger than the limit of %u bytes", name, len,
                     (unsigned)CU_MAX_SCENE_BYTES);
        return CU_EXIT_INPUT;
    }
    cu_doc doc;
    cu_doc_problem pe;
    if (cu_doc_parse(&doc, text, len, name, CU_MAX_JSON_DEPTH, &pe)) {
        cu_status st = parse_error(&doc, &pe, name, err);
        cu_doc_free(&doc);
        return st;
    }
    /* The version decides how the rest reads, so it is checked before anything else. */
    const cu_doc_node *ver = cu_doc_find(doc.root, "version");
    cu_status st = 0;
    if (ver && (ver->kind != CU_DOC_NUMBER || ver->num != CU_SCENE_VERSION)) {
        if (ver->kind == CU_DOC_NUMBER)
            st = cu_doc_fail_path(&doc, ver, "version", err, "unsupported scene version %.17g (this build reads version %d)",
                                  ver->num, CU_SCENE_VERSION);
        else
            st = cu_doc_fail_path(&doc, ver, "version", err, "version must be the number %d, found %s", CU_SCENE_VERSION,
                                  cu_doc_kind_name(ver->kind));
    } else {
        cu_reflect_defaults(&cu_type_scene, s);
        cu_doc_hooks h = scene_hooks(s);
        st = cu_doc_load(&doc, doc.root, "", &cu_type_scene, s, &h, err);
    }
    cu_doc_free(&doc);
    if (st) {
        cu_reflect_free(&cu_type_scene, s);
        memset(s, 0, sizeof *s);
        return st;
    }
    return 0;
}

cu_status cu_scene_load_memory(cu_scene *s, const char *text, size_t len, const char *name, cu_error *err) {
    return load_text(s, text ? text : "", text ? len : 0, name ? name : "<memory>", err);
}

cu_status cu_scene_load_file(cu_scene *s, const char *path, cu_error *err) {
    memset(s, 0, sizeof *s);
    /* The path is kept for resolving the files the scene names: never keep a truncated one. */
    if (strlen(path) >= sizeof s->path) {
        cu_error_set(err, CU_EXIT_INPUT, "%.64s...: scene path longer than %zu bytes", path, sizeof s->path - 1);
        return CU_EXIT_INPUT;
    }
    struct stat st;
    if (stat(path, &st) == 0 && S_ISREG(st.st_mode) && (uint64_t)st.st_size > CU_MAX_SCENE_BYTES) {
        cu_error_set(err, CU_EXIT_INPUT, "%s:1:1: scene is %llu bytes, larger than the limit of %u bytes", path,
                     (unsigned long long)st.st_size, (unsigned)CU_MAX_SCENE_BYTES);
        return CU_EXIT_INPUT;
    }
    if (stat(path, &st) == 0 && S_ISDIR(st.st_mode)) {
        cu_error_set(err, CU_EXIT_INPUT, "%s: is a folder, not a scene file", path);
        return CU_EXIT_INPUT;
    }
    size_t len = 0;
    char *text = cu_read_file(path, &len, CU_MAX_SCENE_BYTES, err);
    if (!text) return err ? err->status : CU_EXIT_IO;
    cu_status rc = load_text(s, text, len, path, err);
    free(text);
    if (rc == 0) snprintf(s->path, sizeof s->path, "%s", path);
    return rc;
}

cu_status cu_scene_load_default(cu_scene *s, cu_error *err) {
    const char *t = cu_scene_default_text();
    return load_text(s, t, strlen(t), "<default scene>", err);
}

void cu_scene_free(cu_scene *s) {
    if (!s) return;
    cu_reflect_free(&cu_type_scene, s);
    memset(s, 0, sizeof *s);
}

/* ------------------------------------------------------------------------------------------ */
/* Canonical save                                                                              */

/* The file keeps its fields, not the clouds they make: those are left out of the copy written. */
char *cu_scene_to_json(const cu_scene *s) {
    cu_scene w = *s;
    cu_cloud_desc *own = NULL;
    if (s->field_count > 0 && s->cloud_count > 0) {
        own = malloc(sizeof *own * (size_t)s->cloud_count);
        if (!own) return NULL;
        w.cloud_count = 0;
        for (int i = 0; i < s->cloud_count; i++)
            if (!s->clouds[i].field) own[w.cloud_count++] = s->clouds[i];
        w.clouds = own;
    }
    cu_doc_hooks h = scene_hooks(&w);
    char *text = cu_doc_to_json(&cu_type_scene, &w, &h);
    free(own);
    return text;
}

cu_status cu_scene_save_file(const cu_scene *s, const char *path, cu_error *err) {
    char *text = cu_scene_to_json(s);
    if (!text) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory while writing the scene", path);
        return CU_EXIT_IO;
    }
    cu_remove_stale_temps(path); /* what a killed earlier save left (docs/reliability.md) */
    cu_status rc = cu_write_file_atomic(path, text, strlen(text), err);
    free(text);
    return rc;
}
