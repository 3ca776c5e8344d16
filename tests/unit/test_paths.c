/* test_paths.c — file names written inside input files stay inside the naming file's folder
 * (docs/reliability.md "Paths"; core/util.h cu_path_resolve).
 *
 * Where names are read: playthrough scripts ("scene", "golden"; screenshots are plain names),
 * editor input scripts (screenshot "file", an output: relative to the current folder), bake
 * manifests (every view "file", relative to the manifest's folder). For each: a normal relative
 * name and "a/../b" work, absolute and climbing names are refused with exit 2 and a message
 * naming file:line:col under a contained policy (core/util.h cu_path_policy, what `cumulus` passes
 * unless --allow-any-path), and the zero policy (the library default, and --allow-any-path) lets
 * them through. Through the `cumulus` binary for play and edit --script. */
#include "tests/test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "core/util.h"
#include "playthrough/script.h"
#ifdef CU_TEST_EDITOR
#include "editor/input_script.h"
#endif
#ifdef CU_TEST_RUNTIME
#include "billboard/cloud_runtime.h"
#include "cloud_bake/bake.h"
#endif

static const char *tmp(const char *name) {
    static char bufs[8][1024];
    static int k;
    char *b = bufs[k++ % 8];
    snprintf(b, 1024, "%s/%s", cu_test_tmpdir(), name);
    return b;
}

static void write_text(const char *path, const char *text) {
    CHECK_MSG(cu_write_file_atomic(path, text, strlen(text), NULL) == 0, "cannot write %s", path);
}

/* ---- the rule ---------------------------------------------------------------------------------- */

TEST(paths_rule, relative_absolute_climbing_and_the_asset_root) {
    char out[4096];
    cu_error err = {0};
    CHECK_EQ_INT(cu_path_resolve("pack/scripts", "s.json", "script", false, out, sizeof out, &err), 0);
    CHECK_STR(out, "pack/scripts/s.json");
    CHECK_EQ_INT(cu_path_resolve("pack/scripts", "a/../b/./s.json", "script", false, out, sizeof out, &err), 0);
    CHECK_STR(out, "pack/scripts/b/s.json");
    CHECK_EQ_INT(cu_path_resolve("pack/scripts", "/etc/passwd", "script", false, out, sizeof out, &err), CU_EXIT_INPUT);
    CHECK_STR(err.msg, "/etc/passwd: absolute paths are refused in a script (use --allow-any-path)");
    CHECK_STR(out, "");
    CHECK_EQ_INT(cu_path_resolve("pack/scripts", "../../etc/passwd", "script", false, out, sizeof out, &err),
                 CU_EXIT_INPUT);
    CHECK_STR(err.msg, "../../etc/passwd: path leaves the script's folder (use --allow-any-path)");
    CHECK_EQ_INT(cu_path_resolve(NULL, "../x.png", "script", false, out, sizeof out, &err), CU_EXIT_INPUT);
    CHECK_STR(err.msg, "../x.png: path leaves the current folder (use --allow-any-path)");
    CHECK_EQ_INT(cu_path_resolve(NULL, "shots/x.png", "script", false, out, sizeof out, &err), 0);
    CHECK_STR(out, "shots/x.png");
    /* the flag */
    CHECK_EQ_INT(cu_path_resolve("pack/scripts", "/etc/passwd", "script", true, out, sizeof out, &err), 0);
    CHECK_STR(out, "/etc/passwd");
    CHECK_EQ_INT(cu_path_resolve("pack/scripts", "../../x", "script", true, out, sizeof out, &err), 0);
    CHECK_STR(out, "pack/scripts/../../x");
    /* Inside the shipped assets tree a name may climb to the tree's top, not above it. */
    char assets[1024];
    snprintf(assets, sizeof assets, "%s/assets/scripts", CUMULUS_SOURCE_DIR);
    CHECK_EQ_INT(cu_path_resolve(assets, "../scenes/single_cloud.json", "script", false, out, sizeof out, &err), 0);
    CHECK(strstr(out, "/assets/scripts/../scenes/single_cloud.json") != NULL);
    CHECK_EQ_INT(cu_path_resolve(assets, "../../CMakeLists.txt", "script", false, out, sizeof out, &err),
                 CU_EXIT_INPUT);
    CHECK_STR(err.msg, "../../CMakeLists.txt: path leaves the asset root (use --allow-any-path)");
    CHECK_EQ_INT(cu_path_resolve(assets, "../scenes/../../x", "script", false, out, sizeof out, &err), CU_EXIT_INPUT);
    /* Another tree given by the caller (cumulus: $CUMULUS_ASSETS) is the root of its own files, and
     * the default tree is then an ordinary folder. */
    const char *pack = tmp("pack_assets"), *scripts = tmp("pack_assets/scripts");
    CHECK_EQ_INT(cu_mkdirs(scripts, NULL), 0);
    CHECK_EQ_INT(cu_path_resolve_in(pack, scripts, "../scenes/a.json", "script", false, out, sizeof out, &err), 0);
    CHECK(strstr(out, "/scripts/../scenes/a.json") != NULL);
    CHECK_EQ_INT(cu_path_resolve(scripts, "../scenes/a.json", "script", false, out, sizeof out, &err), CU_EXIT_INPUT);
    CHECK_EQ_INT(cu_path_resolve_in(pack, assets, "../scenes/single_cloud.json", "script", false, out, sizeof out, &err),
                 CU_EXIT_INPUT);
    CHECK_STR(err.msg, "../scenes/single_cloud.json: path leaves the script's folder (use --allow-any-path)");
}

/* ---- playthrough scripts ----------------------------------------------------------------------- */

static cu_status load_script(const char *text, const cu_path_policy *paths, cu_play_script *s, cu_error *err) {
    return cu_play_script_load_memory(s, text, strlen(text), "h.json", "pack", paths, err);
}

TEST(paths_script, hostile_names_refused_with_position) {
    const cu_path_policy in = {.contained = true};
    cu_play_script s;
    cu_error err = {0};
    CHECK_EQ_INT(load_script("{\"version\": 1, \"scene\": \"/etc/passwd\", \"steps\": []}", &in, &s, &err),
                 CU_EXIT_INPUT);
    CHECK_STR(err.msg, "h.json:1:25: \"scene\": /etc/passwd: absolute paths are refused in a script (use "
                       "--allow-any-path)");
    CHECK_EQ_INT(load_script("{\"version\": 1,\n \"scene\": \"../../etc/passwd\", \"steps\": []}", &in, &s, &err),
                 CU_EXIT_INPUT);
    CHECK_STR(err.msg, "h.json:2:11: \"scene\": ../../etc/passwd: path leaves the script's folder (use "
                       "--allow-any-path)");
    CHECK_EQ_INT(load_script("{\"version\": 1, \"scene\": \"default\", \"steps\": [\n"
                             "  {\"t\": 0, \"assert\": \"image\", \"golden\": \"../g.png\", \"max\": 1}]}",
                             &in, &s, &err),
                 CU_EXIT_INPUT);
    CHECK_STR(err.msg, "h.json:2:41: \"golden\": ../g.png: path leaves the script's folder (use --allow-any-path)");
    /* normal names, and "a/../b" inside the folder */
    CHECK_EQ_INT(load_script("{\"version\": 1, \"scene\": \"sub/../scene.json\", \"steps\": [\n"
                             "  {\"t\": 0, \"assert\": \"image\", \"golden\": \"goldens/g.png\", \"max\": 1}]}",
                             &in, &s, &err),
                 0);
    CHECK_STR(s.scene, "pack/scene.json");
    CHECK_STR(s.steps[0].golden, "pack/goldens/g.png");
    cu_play_script_free(&s);
    /* the zero policy (NULL; --allow-any-path) */
    CHECK_EQ_INT(load_script("{\"version\": 1, \"scene\": \"/etc/passwd\", \"steps\": [\n"
                             "  {\"t\": 0, \"assert\": \"image\", \"golden\": \"../g.png\", \"max\": 1}]}",
                             NULL, &s, &err),
                 0);
    CHECK_STR(s.scene, "/etc/passwd");
    CHECK_STR(s.steps[0].golden, "pack/../g.png");
    cu_play_script_free(&s);
    /* The shipped scripts name ../scenes/...: inside the assets tree, accepted. */
    char p[1024];
    snprintf(p, sizeof p, "%s/assets/scripts/circle.json", CUMULUS_SOURCE_DIR);
    CHECK_MSG(cu_play_script_load_file(&s, p, &in, &err) == 0, "%s", err.msg);
    CHECK(strstr(s.scene, "assets/scripts/../scenes/single_cloud.json") != NULL);
    cu_play_script_free(&s);
}

static int run(const char *args, char **err) {
    free(*err);
    *err = NULL;
    return cu_test_run_cumulus(args, NULL, err);
}

TEST(paths_cli, play_refuses_hostile_scripts_unless_allowed) {
    const char *h = tmp("hostile_play.json");
    write_text(h, "{\"version\": 1, \"name\": \"h\",\n \"scene\": \"../../../../etc/passwd\", \"steps\": []}\n");
    char a[4096], want[1200];
    char *err = NULL;
    snprintf(a, sizeof a, "play %s --out %s", h, tmp("hostile_play_out"));
    CHECK_EQ_INT(run(a, &err), 2);
    snprintf(want, sizeof want, "%s:2:11: \"scene\": ../../../../etc/passwd: path leaves the script's folder", h);
    CHECK_MSG(err && strstr(err, want), "stderr: %s", err ? err : "");
#ifndef CUMULUS_HAVE_GL
    /* A build without a renderer refuses the hostile name first (above), then any playthrough. */
    snprintf(a, sizeof a, "--allow-any-path play %s --out %s", h, tmp("hostile_play_out"));
    CHECK_EQ_INT(run(a, &err), 3);
    CHECK_MSG(err && strstr(err, "no renderer") && !strstr(err, "path leaves"), "stderr: %s", err ? err : "");
    free(err);
    return;
#endif
    /* With the flag the name is used: /etc/passwd is then read as a scene, which it is not. */
    snprintf(a, sizeof a, "--allow-any-path play %s --out %s", h, tmp("hostile_play_out"));
    CHECK_EQ_INT(run(a, &err), 2);
    CHECK_MSG(err && strstr(err, "/etc/passwd:") && !strstr(err, "path leaves"), "stderr: %s", err ? err : "");
    snprintf(a, sizeof a, "play %s --allow-any-path --out %s", h, tmp("hostile_play_out"));
    CHECK_EQ_INT(run(a, &err), 2);
    CHECK_MSG(err && !strstr(err, "path leaves"), "the flag after the command: %s", err ? err : "");
    /* The user's own command-line paths are never restricted: an absolute script path is fine. */
    const char *ok = tmp("fine_play.json");
    write_text(ok, "{\"version\": 1, \"name\": \"f\", \"scene\": \"missing.json\", \"steps\": []}\n");
    snprintf(a, sizeof a, "play %s --out %s", ok, tmp("fine_play_out"));
    CHECK_EQ_INT(run(a, &err), 2);
    snprintf(want, sizeof want, "%s/missing.json", cu_test_tmpdir());
    CHECK_MSG(err && strstr(err, want), "a relative scene resolves next to the script: %s", err ? err : "");
    free(err);
}

/* ---- editor input scripts ---------------------------------------------------------------------- */

#ifdef CU_TEST_EDITOR
TEST(paths_editor, screenshot_names) {
    const cu_path_policy in = {.contained = true};
    cu_ed_script s;
    cu_error err = {0};
    const char *t1 = "{\"events\": [\n  {\"frame\": 1, \"type\": \"screenshot\", \"file\": \"../../x.png\"}]}";
    CHECK_EQ_INT(cu_ed_script_parse(&s, t1, "e.json", &in, &err), CU_EXIT_INPUT);
    CHECK_STR(err.msg, "e.json:2:46: events[0]: screenshot \"file\": ../../x.png: path leaves the current folder "
                       "(use --allow-any-path)");
    const char *t2 = "{\"events\": [{\"frame\": 1, \"type\": \"screenshot\", \"file\": \"/tmp/x.png\"}]}";
    CHECK_EQ_INT(cu_ed_script_parse(&s, t2, "e.json", &in, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "e.json:1:") == err.msg && strstr(err.msg, "absolute paths are refused"));
    const char *t3 = "{\"events\": [{\"frame\": 1, \"type\": \"screenshot\", \"file\": \"shots/../a.png\"}]}";
    CHECK_EQ_INT(cu_ed_script_parse(&s, t3, "e.json", &in, &err), 0);
    CHECK_EQ_INT(s.count, 1);
    if (s.count == 1) CHECK_STR(s.items[0].file, "a.png");
    cu_ed_script_free(&s);
    CHECK_EQ_INT(cu_ed_script_parse(&s, t2, "e.json", NULL, &err), 0); /* the zero policy */
    if (s.count == 1) CHECK_STR(s.items[0].file, "/tmp/x.png");
    cu_ed_script_free(&s);
}

/* The position is the refused value's own, from the parse: not an earlier string that happens to
 * spell the same name, and also for a name written with escapes. */
TEST(paths_editor, positions_from_the_parse) {
    const cu_path_policy in = {.contained = true};
    cu_ed_script s;
    cu_error err = {0};
    const char *t1 = "{\"events\": [\n  {\"frame\": 1, \"type\": \"text\", \"text\": \"../y\"},\n"
                     "  {\"frame\": 2, \"type\": \"screenshot\", \"file\": \"../y\"}]}";
    CHECK_EQ_INT(cu_ed_script_parse(&s, t1, "e.json", &in, &err), CU_EXIT_INPUT);
    CHECK_STR(err.msg, "e.json:3:46: events[1]: screenshot \"file\": ../y: path leaves the current folder "
                       "(use --allow-any-path)");
    const char *t2 = "{\"events\": [{\"frame\": 1, \"type\": \"screenshot\",\n \"file\": \"..\\/..\\/x.png\"}]}";
    CHECK_EQ_INT(cu_ed_script_parse(&s, t2, "e.json", &in, &err), CU_EXIT_INPUT);
    CHECK_STR(err.msg, "e.json:2:10: events[0]: screenshot \"file\": ../../x.png: path leaves the current folder "
                       "(use --allow-any-path)");
    /* the other errors of a script are placed too: at the value they are about */
    const char *t3 = "{\"events\": [{\"frame\": 3, \"type\": \"close\"},\n  {\"frame\": 1, \"type\": \"close\"}]}";
    CHECK_EQ_INT(cu_ed_script_parse(&s, t3, "e.json", &in, &err), CU_EXIT_INPUT);
    CHECK_STR(err.msg, "e.json:2:13: events[1]: frames must not decrease");
    CHECK_EQ_INT(cu_ed_script_parse(&s, "{\"events\":\n  [1, 2", "e.json", &in, &err), CU_EXIT_INPUT);
    CHECK_MSG(strstr(err.msg, "e.json:2:") == err.msg && strstr(err.msg, "\"events\" array"), "%s", err.msg);
}

TEST(paths_cli, edit_refuses_hostile_scripts) {
    const char *h = tmp("hostile_edit.json");
    write_text(h, "{\"events\": [{\"frame\": 1, \"type\": \"screenshot\", \"file\": \"/tmp/cumulus-x.png\"}]}");
    char a[2048];
    char *err = NULL;
    snprintf(a, sizeof a, "edit default --script %s", h);
    CHECK_EQ_INT(run(a, &err), 2);
    CHECK_MSG(err && strstr(err, "hostile_edit.json:1:") && strstr(err, "absolute paths are refused"), "stderr: %s",
              err ? err : "");
    free(err);
}
#endif

/* ---- bake manifests ---------------------------------------------------------------------------- */

#ifdef CU_TEST_RUNTIME
static const char *k_small =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"bake\": {\"views\": 8, \"resolution\": 16, \"voxels\": 16, \"orders\": 1, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [300, 200, 250], \"density_center\": 1,"
    " \"density_surface\": 0.2}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

/* Load DIR's manifest into a fresh module of the scene under the policy `paths`; returns the
 * status, *loaded the clouds. */
static cu_status load_into_fresh(const cu_scene *sc, const cu_path_policy *paths, const char *dir, int *loaded,
                                 cu_error *err) {
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = sc, .no_bake = true, .keep_images = true,
                                                          .paths = *paths});
    cu_clouds_spawn(m);
    cu_status st = cu_clouds_load_manifest(m, dir, loaded, err);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    return st;
}

/* Copy root/bake/manifest.json to root/<name>/manifest.json with every "file": "X" made "<prefix>X". */
static void hostile_manifest(const char *root, const char *name, const char *prefix) {
    char src[1300], dst[1300], dir[1200];
    snprintf(src, sizeof src, "%s/bake/manifest.json", root);
    snprintf(dir, sizeof dir, "%s/%s", root, name);
    snprintf(dst, sizeof dst, "%s/manifest.json", dir);
    CHECK(cu_mkdirs(dir, NULL) == 0);
    char *t = cu_read_file(src, NULL, 0, NULL);
    CHECK(t != NULL);
    if (!t) return;
    size_t cap = strlen(t) * 3 + 4096, n = 0;
    char *o = malloc(cap);
    const char *key = "\"file\":\t\""; /* as cJSON prints it */
    for (const char *p = t; *p;) {
        if (!strncmp(p, key, strlen(key))) {
            n += (size_t)snprintf(o + n, cap - n, "%s%s", key, prefix);
            p += strlen(key);
        } else {
            o[n++] = *p++;
        }
    }
    o[n] = 0;
    write_text(dst, o);
    free(o);
    free(t);
}

TEST(paths_manifest, view_files_stay_inside_the_bake_folder) {
    cu_scene sc;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_memory(&sc, k_small, strlen(k_small), "small", &err), 0);
    char root[1024], bake[1100], evil[1100];
    snprintf(root, sizeof root, "%s/manifest_paths", cu_test_tmpdir());
    snprintf(bake, sizeof bake, "%s/bake", root);
    cu_bake_report rep;
    CHECK_MSG(cu_bake_scene(&(cu_bake_desc){.scene = &sc, .out_dir = bake, .threads = 2}, &rep, &err) == 0, "bake: %s",
              err.msg);
    const cu_path_policy in = {.contained = true};
    int loaded = -1;
    CHECK_MSG(load_into_fresh(&sc, &in, bake, &loaded, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(loaded, 1); /* the bake's own relative names */
    /* The same files, named from a sibling folder through "..": refused, nothing loaded. */
    hostile_manifest(root, "evil", "../bake/");
    snprintf(evil, sizeof evil, "%s/evil", root);
    loaded = -1;
    CHECK_EQ_INT(load_into_fresh(&sc, &in, evil, &loaded, &err), CU_EXIT_INPUT);
    CHECK_EQ_INT(loaded, 0);
    /* at the line and column of the first view's "file" value, counted here from the text */
    char want[1400], mp[1300];
    snprintf(mp, sizeof mp, "%s/manifest.json", evil);
    char *mt = cu_read_file(mp, NULL, 0, NULL);
    const char *fv = mt ? strstr(mt, "\"file\":\t\"") : NULL;
    CHECK(fv != NULL);
    int line = 1, col = 1;
    for (const char *p = mt; fv && p < fv + strlen("\"file\":\t"); p++) {
        if (*p == '\n') {
            line++;
            col = 1;
        } else {
            col++;
        }
    }
    free(mt);
    snprintf(want, sizeof want, "%s:%d:%d: clouds[0].views[0].file: ", mp, line, col);
    CHECK_MSG(strstr(err.msg, want) == err.msg, "%s (want %s)", err.msg, want);
    CHECK_MSG(strstr(err.msg, ": clouds[0].views[0].file: ../bake/cloud_0_a/view_000.png: path leaves the manifest's "
                              "folder (use --allow-any-path)"),
              "%s", err.msg);
    hostile_manifest(root, "abs", "/");
    snprintf(evil, sizeof evil, "%s/abs", root);
    CHECK_EQ_INT(load_into_fresh(&sc, &in, evil, &loaded, &err), CU_EXIT_INPUT);
    CHECK_MSG(strstr(err.msg, "absolute paths are refused in a manifest"), "%s", err.msg);
    /* "x/../b" inside the folder is fine (x exists: the OS resolves the name as written) */
    hostile_manifest(root, "bake", "x/../");
    char x[1200];
    snprintf(x, sizeof x, "%s/x", bake);
    CHECK(cu_mkdirs(x, NULL) == 0);
    loaded = -1;
    CHECK_MSG(load_into_fresh(&sc, &in, bake, &loaded, &err) == 0, "x/..: %s", err.msg);
    CHECK_EQ_INT(loaded, 1);
    /* The zero policy (--allow-any-path): the sibling folder's names are followed and the views load. */
    snprintf(evil, sizeof evil, "%s/evil", root);
    loaded = -1;
    CHECK_MSG(load_into_fresh(&sc, &(cu_path_policy){0}, evil, &loaded, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(loaded, 1);
    /* Contained, with the caller's assets tree holding both folders: "../bake/" stays inside it. */
    loaded = -1;
    CHECK_MSG(load_into_fresh(&sc, &(cu_path_policy){.assets_dir = root, .contained = true}, evil, &loaded, &err) == 0,
              "%s", err.msg);
    CHECK_EQ_INT(loaded, 1);
    cu_scene_free(&sc);
}
#endif
