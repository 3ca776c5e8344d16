/* cmd_scene.c — `cumulus scene check|format|schema`: scene files from the command line (SPEC §7).
 *
 * check   loads a scene and reports the first error as "file:line:col: what (key path)" (exit 2)
 *         or a one-line summary (exit 0); unknown keys are warnings on stderr.
 * format  rewrites a scene in canonical form (key order of the tables, shortest round-tripping
 *         numbers) to stdout or, atomically, to --out FILE.
 * schema  prints every key of the format from the reflection tables as Markdown, so docs/scene.md
 *         is generated from the same tables the loader uses and cannot drift from it.
 * SCENE may be "default" or "-" for the embedded default scene.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"
#include "scene/scene.h"

static cu_status load_arg(const char *arg, cu_scene *s, cu_error *err) {
    if (!strcmp(arg, "-") || !strcmp(arg, "default")) return cu_scene_load_default(s, err);
    return cu_scene_load_file(s, arg, err);
}

/* Parse "SCENE [--out FILE]" (--out only where `out` is non-NULL) and load the scene. Returns 0,
 * or the exit code after printing why (a flag, a second scene, no scene, or the loader's
 * file:line:col message). */
static int scene_args(const char *cmd, int argc, char **argv, const char **out, const char **path, cu_scene *s) {
    *path = NULL;
    for (int i = 1; i < argc; i++) {
        int r;
        if (out && (r = cu_flag_str(argc, argv, &i, "--out", out))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if (argv[i][0] == '-' && argv[i][1]) {
            cu_cli_error(cmd, "%s: unknown flag", argv[i]);
            return CU_EXIT_INPUT;
        }
        if (*path) {
            cu_cli_error(cmd, "%s: only one scene may be given", argv[i]);
            return CU_EXIT_INPUT;
        }
        *path = argv[i];
    }
    if (!*path) {
        cu_cli_error(cmd, "SCENE: missing (a scene file, or 'default')");
        return CU_EXIT_INPUT;
    }
    cu_error err = {0};
    cu_status st = load_arg(*path, s, &err);
    if (st) fprintf(stderr, "%s\n", err.msg);
    return st;
}

static int scene_check(int argc, char **argv) {
    const char *path;
    cu_scene s;
    cu_status st = scene_args("scene check", argc, argv, NULL, &path, &s);
    if (st) return st;
    int ell = 0;
    for (int i = 0; i < s.cloud_count; i++) ell += s.clouds[i].ellipsoid_count;
    printf("%s: ok: %d clouds, %d ellipsoids, terrain %s, shadows %s\n", path, s.cloud_count, ell,
           s.has_terrain ? "yes" : "no",
           cu_reflect_enum_name(cu_reflect_field(&cu_type_scene, "shadows")->enums, s.shadows));
    cu_scene_free(&s);
    return 0;
}

static int scene_format(int argc, char **argv) {
    const char *path, *out = NULL;
    cu_scene s;
    cu_error err = {0};
    cu_status st = scene_args("scene format", argc, argv, &out, &path, &s);
    if (st) return st;
    if (out) {
        st = cu_scene_save_file(&s, out, &err);
        if (st) fprintf(stderr, "%s\n", err.msg);
    } else {
        char *t = cu_scene_to_json(&s);
        if (!t || fputs(t, stdout) == EOF || fflush(stdout) != 0) {
            fprintf(stderr, "cumulus scene format: cannot write the scene to stdout\n");
            st = CU_EXIT_IO;
        }
        free(t);
    }
    cu_scene_free(&s);
    return st;
}

/* ---- schema ---------------------------------------------------------------------------- */

static void fmt_num(char *b, size_t cap, const cu_field *f, double v) {
    if (f->type == CU_F_F64 || f->type == CU_F_F32) snprintf(b, cap, "%.10g", v);
    else snprintf(b, cap, "%.0f", v);
}

static void type_text(const cu_field *f, char *b, size_t cap) {
    const char *base = "?";
    switch (f->type) {
    case CU_F_BOOL: base = "boolean"; break;
    case CU_F_I32:
    case CU_F_U32:
    case CU_F_U64: base = "integer"; break;
    case CU_F_F32:
    case CU_F_F64: base = "number"; break;
    case CU_F_STR: snprintf(b, cap, "string"); return;
    case CU_F_ENUM: {
        size_t o = (size_t)snprintf(b, cap, "one of ");
        for (const cu_enum_item *e = f->enums; e && e->name && o < cap; e++)
            o += (size_t)snprintf(b + o, cap - o, "%s`\"%s\"`", e == f->enums ? "" : ", ", e->name);
        return;
    }
    case CU_F_STRUCT: snprintf(b, cap, "object (%s)", f->sub->name); return;
    case CU_F_ARRAY: snprintf(b, cap, "array of %s", f->sub->name); return;
    }
    if (f->count > 1) snprintf(b, cap, "[%s × %d]", base, f->count);
    else snprintf(b, cap, "%s", base);
}

static void default_text(const cu_field *f, char *b, size_t cap) {
    char n[40];
    if (f->flags & CU_FIELD_REQUIRED) {
        snprintf(b, cap, "**required**");
        return;
    }
    switch (f->type) {
    case CU_F_STRUCT:
        snprintf(b, cap, (f->flags & CU_FIELD_PRESENCE) ? "absent" : "all defaults");
        return;
    case CU_F_ARRAY: snprintf(b, cap, "`[]`"); return;
    case CU_F_STR: snprintf(b, cap, "`\"\"`"); return;
    case CU_F_ENUM: snprintf(b, cap, "`\"%s\"`", cu_reflect_enum_name(f->enums, (int)f->def)); return;
    case CU_F_BOOL: snprintf(b, cap, f->def != 0 ? "`true`" : "`false`"); return;
    default: break;
    }
    fmt_num(n, sizeof n, f, f->def);
    if (f->count == 2) snprintf(b, cap, "`[%s, %s]`", n, n);
    else if (f->count > 1) snprintf(b, cap, "`[%s, %s, %s%s]`", n, n, n, f->count > 3 ? ", ..." : "");
    else snprintf(b, cap, "`%s`", n);
}

static void range_text(const cu_field *f, char *b, size_t cap) {
    b[0] = 0;
    if (f->type == CU_F_ARRAY) {
        if (f->max_count > 0) snprintf(b, cap, "at most %d elements", f->max_count);
        return;
    }
    if (f->type == CU_F_STR) {
        snprintf(b, cap, "at most %d bytes", f->count - 1);
        return;
    }
    if (f->min > f->max || f->type == CU_F_ENUM || f->type == CU_F_STRUCT) return;
    char lo[40], hi[40];
    fmt_num(lo, sizeof lo, f, f->min);
    fmt_num(hi, sizeof hi, f, f->max);
    snprintf(b, cap, "%s … %s", lo, hi);
}

static void print_type(const cu_type *t, const char *path, const cu_type **seen, int *nseen) {
    for (int i = 0; i < *nseen; i++)
        if (seen[i] == t) return;
    seen[(*nseen)++] = t;
    printf("### `%s` (%s)\n\n", path, t->name);
    printf("| key | type | default | range | units | meaning |\n|---|---|---|---|---|---|\n");
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->flags & CU_FIELD_NOSAVE) continue;
        char ty[256], def[160], rg[160];
        type_text(f, ty, sizeof ty);
        default_text(f, def, sizeof def);
        range_text(f, rg, sizeof rg);
        printf("| `%s` | %s | %s | %s | %s | %s%s |\n", f->name, ty, def, rg, f->units ? f->units : "",
               f->doc ? f->doc : "", (f->flags & CU_FIELD_UNIT) ? " (normalised to unit length)" : "");
    }
    printf("\n");
    for (int k = 0; k < t->field_count; k++) {
        const cu_field *f = &t->fields[k];
        if (f->type != CU_F_STRUCT && f->type != CU_F_ARRAY) continue;
        char sub[256];
        if (!path[0] || !strcmp(path, "(top level)"))
            snprintf(sub, sizeof sub, "%s%s", f->name, f->type == CU_F_ARRAY ? "[]" : "");
        else
            snprintf(sub, sizeof sub, "%s.%s%s", path, f->name, f->type == CU_F_ARRAY ? "[]" : "");
        print_type(f->sub, sub, seen, nseen);
    }
}

static int scene_schema(int argc, char **argv) {
    if (argc > 1) {
        cu_cli_error("scene schema", "%s: takes no arguments", argv[1]);
        return CU_EXIT_INPUT;
    }
    printf("## Keys (generated by `cumulus scene schema` from systems/scene/scene_types.c)\n\n"
           "Ranges are inclusive. A key not given takes its default; a **required** key must be given "
           "when its object is. Objects marked \"absent\" are optional sections: leaving them out means "
           "the feature is off (no terrain) or inherited (a cloud's bake). A type shown once is not "
           "repeated where it appears again.\n\n");
    const cu_type *seen[32];
    int nseen = 0;
    print_type(&cu_type_scene, "(top level)", seen, &nseen);
    return 0;
}

CU_COMMAND(cmd_scene, "scene",
           "check SCENE | format SCENE [--out FILE] | schema\n"
           "  check   validate a scene (errors name file:line:col; exit 2)\n"
           "  format  write the scene in canonical form to stdout or --out FILE (atomic)\n"
           "  schema  print every scene key (type, default, range, units) as Markdown\n"
           "  SCENE may be 'default' or '-' for the embedded default scene",
           "check, format or describe scene files") {
    if (argc < 2) {
        cu_cli_error("scene", "missing subcommand (check, format or schema)");
        return CU_EXIT_INPUT;
    }
    if (!strcmp(argv[1], "check")) return scene_check(argc - 1, argv + 1);
    if (!strcmp(argv[1], "format")) return scene_format(argc - 1, argv + 1);
    if (!strcmp(argv[1], "schema")) return scene_schema(argc - 1, argv + 1);
    cu_cli_error("scene", "%s: unknown subcommand (check, format or schema)", argv[1]);
    return CU_EXIT_INPUT;
}
