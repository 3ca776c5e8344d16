/* test_limits.c — the limits and path rules (docs/reliability.md), through the library and the CLI.
 *
 * Limits: voxels per side ≤ 512, views ≤ 1024, resolution ≤ 4096, ellipsoids per cloud ≤ 4096,
 * scene file ≤ 64 MiB, JSON nesting ≤ 64 levels. Each is checked at the limit (accepted) and one
 * past it (refused with CU_EXIT_INPUT and a message naming the place), in a scene loaded from
 * memory, in a scene file given to `cumulus bake`, and as a flag where a flag exists.
 * Paths: cu_scene_resolve_path (scene-relative names, absolute names and ".." refused unless
 * allow_any, symbolic links), and hostile output paths given to `cumulus bake --out` and
 * `cumulus render --out`: exit 2 or 3 with a message, never a signal, never a half-written file.
 * The binary comes from CUMULUS_BIN (set by tests/fuzz/fuzz.cmake).
 */
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "core/log.h"
#include "core/util.h"
#include "scene/scene.h"
#include "scene/scene_path.h"
#include "tests/test.h"

/* ---- helpers --------------------------------------------------------------------------------- */

static const char *bin(void) {
    const char *b = getenv("CUMULUS_BIN");
    return b && *b ? b : "./cumulus";
}

static char g_err[8192];

/* Run cumulus with the given arguments (NULL-terminated), no shell; stderr into g_err. Returns the
 * exit status, or 1000 + signal number when it died of a signal (docs/contract.md §6.3: "never a signal"). */
static int run_cli(const char *first, ...) {
    const char *argv[64];
    int n = 0;
    argv[n++] = bin();
    va_list ap;
    va_start(ap, first);
    for (const char *a = first; a && n < 63; a = va_arg(ap, const char *)) argv[n++] = a;
    va_end(ap);
    argv[n] = NULL;
    char ef[600];
    snprintf(ef, sizeof ef, "%s/stderr.txt", cu_test_tmpdir());
    pid_t pid = fork();
    if (pid == 0) {
        int fd = open(ef, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        int dn = open("/dev/null", O_WRONLY);
        if (fd >= 0) dup2(fd, 2);
        if (dn >= 0) dup2(dn, 1);
        execv(argv[0], (char *const *)argv);
        _exit(127);
    }
    int st = 0;
    waitpid(pid, &st, 0);
    char *e = cu_read_file(ef, NULL, 0, NULL);
    snprintf(g_err, sizeof g_err, "%s", e ? e : "");
    free(e);
    if (WIFSIGNALED(st)) return 1000 + WTERMSIG(st);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

static void write_text(const char *path, const char *text) {
    cu_error err = {0};
    CHECK_MSG(cu_write_file_atomic(path, text, strlen(text), &err) == 0, "%s: %s", path, err.msg);
}

static const char *tmp_path(const char *name) {
    static char buf[8][700];
    static int k;
    char *p = buf[k++ & 7];
    snprintf(p, sizeof buf[0], "%s/%s", cu_test_tmpdir(), name);
    return p;
}

/* A small valid scene. `bake` is one "key": value pair that replaces the same key of the small
 * default bake settings; `ellipsoids` replaces the cloud's list when given. */
static char *make_scene(const char *bake, const char *ellipsoids) {
    const char *one = "{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, "
                      "\"density_surface\": 0.2}";
    const char *keys[] = {"\"views\": 2", "\"resolution\": 8", "\"voxels\": 8", "\"orders\": 1",
                          "\"pattern_radius\": 1"};
    char settings[512] = "";
    size_t sl = 0;
    for (int i = 0; i < 5; i++) {
        const char *k = keys[i];
        size_t kl = (size_t)(strchr(k, ':') - k);
        if (bake && !strncmp(bake, k, kl)) k = bake;
        sl += (size_t)snprintf(settings + sl, sizeof settings - sl, "%s%s", i ? ", " : "", k);
    }
    size_t cap = 4096 + (ellipsoids ? strlen(ellipsoids) : 0);
    char *s = malloc(cap);
    snprintf(s, cap,
             "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},\n"
             " \"bake\": {%s},\n"
             " \"clouds\": [{\"name\": \"c\", \"position\": [0, 1500, 0], \"extinction\": 0.01,\n"
             "   \"ellipsoids\": [%s]}],\n"
             " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60}}\n",
             settings, ellipsoids ? ellipsoids : one);
    return s;
}

static char *many_ellipsoids(int n) {
    size_t cap = (size_t)n * 120 + 16;
    char *s = malloc(cap);
    size_t len = 0;
    for (int i = 0; i < n; i++)
        len += (size_t)snprintf(s + len, cap - len,
                                "%s{\"center\": [%d, 0, 0], \"radii\": [40, 25, 30], \"density_center\": 1, "
                                "\"density_surface\": 0.2}",
                                i ? "," : "", i % 100);
    return s;
}

static cu_status load_mem(const char *text, cu_error *err) {
    cu_scene s;
    cu_status st = cu_scene_load_memory(&s, text, strlen(text), "limits.json", err);
    if (st == 0) cu_scene_free(&s);
    return st;
}

#define CHECK_REFUSED(text, needle)                                                              \
    do {                                                                                         \
        cu_error _e = {0};                                                                       \
        cu_status _st = load_mem((text), &_e);                                                   \
        CHECK_MSG(_st == CU_EXIT_INPUT, "expected refusal (%s), got %d: %s", needle, _st, _e.msg); \
        CHECK_MSG(strstr(_e.msg, needle) != NULL, "message lacks '%s': %s", needle, _e.msg);     \
        CHECK_MSG(strstr(_e.msg, "limits.json:") == _e.msg, "message does not start with the file: %s", _e.msg); \
    } while (0)

#define CHECK_ACCEPTED(text)                                                                     \
    do {                                                                                         \
        cu_error _e = {0};                                                                       \
        cu_status _st = load_mem((text), &_e);                                                   \
        CHECK_MSG(_st == 0, "expected acceptance, got %d: %s", _st, _e.msg);                     \
    } while (0)

/* ---- limits through the library ------------------------------------------------------------ */

TEST(limits, bake_settings_at_and_past_the_limit) {
    char *s;
    s = make_scene("\"voxels\": 512", NULL); CHECK_ACCEPTED(s); free(s);
    s = make_scene("\"voxels\": 513", NULL); CHECK_REFUSED(s, "voxels"); free(s);
    s = make_scene("\"views\": 1024", NULL); CHECK_ACCEPTED(s); free(s);
    s = make_scene("\"views\": 1025", NULL); CHECK_REFUSED(s, "views"); free(s);
    s = make_scene("\"resolution\": 4096", NULL); CHECK_ACCEPTED(s); free(s);
    s = make_scene("\"resolution\": 4097", NULL); CHECK_REFUSED(s, "resolution"); free(s);
    s = make_scene("\"voxels\": 1e300", NULL); CHECK_REFUSED(s, "voxels"); free(s);
    s = make_scene("\"views\": -1", NULL); CHECK_REFUSED(s, "views"); free(s);
}

TEST(limits, cloud_override_past_the_limit_is_refused) {
    char *t = make_scene(NULL, NULL);
    char *at = strstr(t, "\"extinction\"");
    char buf[8192];
    snprintf(buf, sizeof buf, "%.*s\"bake\": {\"voxels\": 100000}, %s", (int)(at - t), t, at);
    CHECK_REFUSED(buf, "voxels");
    free(t);
}

TEST(limits, ellipsoids_per_cloud) {
    char *e = many_ellipsoids(CU_MAX_ELLIPSOIDS);
    char *s = make_scene(NULL, e);
    CHECK_ACCEPTED(s);
    free(s);
    free(e);
    e = many_ellipsoids(CU_MAX_ELLIPSOIDS + 1);
    s = make_scene(NULL, e);
    CHECK_REFUSED(s, "ellipsoids");
    free(s);
    free(e);
}

TEST(limits, json_nesting_depth) {
    /* 64 levels in all (the scene object is the first) load; 65 are refused before cJSON runs. */
    for (int depth = 63; depth <= 64; depth++) {
        char buf[4096];
        char *base = make_scene(NULL, NULL);
        int n = snprintf(buf, sizeof buf, "%.*s, \"x_unknown\": ", (int)(strrchr(base, '}') - base), base);
        free(base);
        for (int i = 0; i < depth; i++) buf[n++] = '[';
        for (int i = 0; i < depth; i++) buf[n++] = ']';
        buf[n++] = '}';
        buf[n] = 0;
        cu_log_set_level(CU_LOG_ERROR); /* the unknown key is a warning */
        if (depth == 63) {
            CHECK_ACCEPTED(buf);
        } else {
            CHECK_REFUSED(buf, "nesting deeper than 64 levels");
        }
        cu_log_set_level(CU_LOG_INFO);
    }
    /* Brackets inside strings do not count. */
    char buf[4096];
    char *base = make_scene(NULL, NULL);
    int n = snprintf(buf, sizeof buf, "%.*s, \"x_unknown\": \"", (int)(strrchr(base, '}') - base), base);
    free(base);
    for (int i = 0; i < 200; i++) buf[n++] = '[';
    snprintf(buf + n, sizeof buf - (size_t)n, "\"}");
    cu_log_set_level(CU_LOG_ERROR);
    CHECK_ACCEPTED(buf);
    cu_log_set_level(CU_LOG_INFO);
}

TEST(limits, scene_size) {
    size_t len = (size_t)CU_MAX_SCENE_BYTES + 1;
    char *big = malloc(len);
    memset(big, ' ', len);
    big[0] = '{';
    big[len - 1] = '}';
    cu_scene s;
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(&s, big, len, "big.json", &err);
    CHECK_EQ_INT(st, CU_EXIT_INPUT);
    CHECK_MSG(strstr(err.msg, "big.json:1:1: scene is 67108865 bytes, larger than the limit of 67108864 bytes"),
              "msg: %s", err.msg);
    free(big);
}

/* ---- limits through the CLI ------------------------------------------------------------------ */

static void expect(int rc, int want, const char *needle, const char *what) {
    CHECK_MSG(rc < 1000, "%s: killed by signal %d", what, rc - 1000);
    CHECK_MSG(rc == want, "%s: exit %d, expected %d; stderr: %s", what, rc, want, g_err);
    if (needle) CHECK_MSG(strstr(g_err, needle) != NULL, "%s: stderr lacks '%s': %s", what, needle, g_err);
}

TEST(limits_cli, bake_flags_past_the_limit_exit_2) {
    const char *scene = tmp_path("small.json");
    char *s = make_scene(NULL, NULL);
    write_text(scene, s);
    free(s);
    const char *out = tmp_path("flags-out");
    expect(run_cli("bake", scene, "--out", out, "--voxels", "513", NULL), 2, "--voxels", "bake --voxels 513");
    expect(run_cli("bake", scene, "--out", out, "--views", "1025", NULL), 2, "--views", "bake --views 1025");
    expect(run_cli("bake", scene, "--out", out, "--resolution", "4097", NULL), 2, "--resolution",
           "bake --resolution 4097");
    expect(run_cli("bake", scene, "--out", out, "--voxels", "99999999999999999999", NULL), 2, "--voxels",
           "bake --voxels overflow");
    expect(run_cli("render", scene, "--eye", "0,0,0", "--look", "0,1,0", "--voxels", "513", "--out",
                   tmp_path("r.png"), NULL),
           2, "--voxels", "render --voxels 513");
    struct stat sb;
    CHECK_MSG(stat(out, &sb) != 0, "a refused bake created %s", out);
}

TEST(limits_cli, scene_files_past_the_limits_exit_2_with_position) {
    struct { const char *bake, *needle; } cases[] = {
        {"\"voxels\": 513", "voxels"},
        {"\"views\": 1025", "views"},
        {"\"resolution\": 4097", "resolution"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        const char *p = tmp_path("limit.json");
        char *s = make_scene(cases[i].bake, NULL);
        write_text(p, s);
        free(s);
        int rc = run_cli("bake", p, "--out", tmp_path("limit-out"), NULL);
        expect(rc, 2, cases[i].needle, cases[i].bake);
        CHECK_MSG(strstr(g_err, "limit.json:2:"), "%s: no file:line:col: %s", cases[i].bake, g_err);
    }
    /* too many ellipsoids */
    char *e = many_ellipsoids(CU_MAX_ELLIPSOIDS + 1);
    char *s = make_scene(NULL, e);
    const char *p = tmp_path("ellipsoids.json");
    write_text(p, s);
    free(s);
    free(e);
    expect(run_cli("bake", p, "--out", tmp_path("limit-out"), NULL), 2, "ellipsoids", "4097 ellipsoids");
    /* nesting */
    char deep[400];
    int n = snprintf(deep, sizeof deep, "{\"version\": 1,\n \"x\": ");
    for (int i = 0; i < 100; i++) deep[n++] = '[';
    for (int i = 0; i < 100; i++) deep[n++] = ']';
    snprintf(deep + n, sizeof deep - (size_t)n, "}\n");
    p = tmp_path("deep.json");
    write_text(p, deep);
    expect(run_cli("bake", p, "--out", tmp_path("limit-out"), NULL), 2, "nesting deeper than 64 levels", "deep");
    CHECK_MSG(strstr(g_err, "deep.json:2:"), "deep: no file:line:col: %s", g_err);
    /* a sparse file one byte past the size limit: refused from its size, before it is read */
    p = tmp_path("huge.json");
    int fd = open(p, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    CHECK(fd >= 0);
    if (fd >= 0) {
        CHECK(ftruncate(fd, (off_t)CU_MAX_SCENE_BYTES + 1) == 0);
        close(fd);
        expect(run_cli("bake", p, "--out", tmp_path("limit-out"), NULL), 2, "larger than the limit", "huge");
        unlink(p);
    }
    struct stat sb;
    CHECK_MSG(stat(tmp_path("limit-out"), &sb) != 0, "a refused bake created its output folder");
}

/* ---- paths ----------------------------------------------------------------------------------- */

static cu_status resolve(const char *scene_path, const char *name, bool any, char *out, size_t cap, cu_error *err) {
    cu_scene s;
    memset(&s, 0, sizeof s);
    snprintf(s.path, sizeof s.path, "%s", scene_path);
    return cu_scene_resolve_path(&s, name, out, cap, any, err);
}

static void expect_path(const char *scene, const char *name, bool any, const char *want) {
    char out[4096];
    cu_error err = {0};
    cu_status st = resolve(scene, name, any, out, sizeof out, &err);
    CHECK_MSG(st == 0, "%s in %s: refused: %s", name, scene, err.msg);
    if (st == 0) CHECK_MSG(!strcmp(out, want), "%s in %s: %s, expected %s", name, scene, out, want);
}

static void expect_refused(const char *scene, const char *name, bool any, const char *needle) {
    char out[4096] = "x";
    cu_error err = {0};
    cu_status st = resolve(scene, name, any, out, sizeof out, &err);
    CHECK_MSG(st == CU_EXIT_INPUT, "%s in %s: accepted as %s", name, scene, out);
    CHECK_MSG(out[0] == 0, "%s: out not cleared on refusal", name);
    CHECK_MSG(strstr(err.msg, needle), "%s: message lacks '%s': %s", name, needle, err.msg);
}

TEST(paths, names_resolve_against_the_scene_folder) {
    expect_path("scenes/valley/scene.json", "tex.png", false, "scenes/valley/tex.png");
    expect_path("scenes/valley/scene.json", "./img/./a.png", false, "scenes/valley/img/a.png");
    expect_path("scenes/valley/scene.json", "img//a.png", false, "scenes/valley/img/a.png");
    expect_path("scenes/valley/scene.json", "img/../b.png", false, "scenes/valley/b.png");
    expect_path("scenes/valley/scene.json", "a/b/../../c.png", false, "scenes/valley/c.png");
    expect_path("scene.json", "tex.png", false, "tex.png");     /* folder "." */
    expect_path("", "tex.png", false, "tex.png");               /* from memory: current folder */
    expect_path("/srv/s/scene.json", "t.png", false, "/srv/s/t.png");
    expect_path("/scene.json", "t.png", false, "/t.png");
    expect_path("scenes/valley/scene.json", "a/", false, "scenes/valley/a"); /* trailing slash dropped */
}

TEST(paths, absolute_and_climbing_names_are_refused) {
    const char *sc = "scenes/valley/scene.json";
    expect_refused(sc, "/etc/passwd", false, "absolute paths are refused in a scene (use --allow-any-path)");
    expect_refused(sc, "../other/tex.png", false, "path leaves the scene's folder (use --allow-any-path)");
    expect_refused(sc, "a/../../tex.png", false, "leaves the scene's folder");
    expect_refused(sc, "./../tex.png", false, "leaves the scene's folder");
    expect_refused(sc, "a/./../..", false, "leaves the scene's folder");
    expect_refused(sc, "..", false, "leaves the scene's folder");
    expect_refused(sc, "", false, "empty file name");
    expect_refused(sc, ".", false, "names a folder");
    expect_refused(sc, "a/..", false, "names a folder");
    expect_refused(sc, "//", true, "names a folder");
    /* A name that merely looks like "..": allowed, it is a file called "..x". */
    expect_path(sc, "..x", false, "scenes/valley/..x");
    expect_path(sc, "x..", false, "scenes/valley/x..");
}

TEST(paths, allow_any_path) {
    const char *sc = "scenes/valley/scene.json";
    expect_path(sc, "/etc/passwd", true, "/etc/passwd");
    expect_path(sc, "/a/../etc/./x", true, "/etc/x");
    expect_path(sc, "/../x", true, "/x");
    expect_path(sc, "../shared/t.png", true, "scenes/valley/../shared/t.png");
    expect_path(sc, "../../t.png", true, "scenes/valley/../../t.png");
    expect_path("", "../t.png", true, "../t.png");
}

TEST(paths, long_names_and_small_buffers) {
    char name[5000];
    memset(name, 'a', sizeof name - 1);
    name[sizeof name - 1] = 0;
    expect_refused("s/scene.json", name, false, "path longer than");
    char out[16];
    cu_error err = {0};
    CHECK_EQ_INT(resolve("scenes/valley/scene.json", "texture.png", false, out, sizeof out, &err), CU_EXIT_INPUT);
    CHECK_MSG(strstr(err.msg, "does not fit in 16 bytes"), "msg: %s", err.msg);
    CHECK_EQ_INT(out[0], 0);
    /* cap 0 must not write */
    CHECK_EQ_INT(resolve("s/scene.json", "t.png", false, out, 0, &err), CU_EXIT_INPUT);
}

/* The check is lexical (scene_path.h): a symbolic link inside the scene's folder is trusted like
 * the folder. A link pointing outside therefore lets a name reach outside — the folder's owner
 * put it there. This test pins that behaviour down so a change is deliberate. */
TEST(paths, symlinks_are_followed_lexically) {
    const char *dir = tmp_path("linkscene");
    cu_mkdirs(dir, NULL);
    char link[800], scene[800], out[4096];
    snprintf(link, sizeof link, "%s/outside", dir);
    snprintf(scene, sizeof scene, "%s/scene.json", dir);
    unlink(link);
    CHECK(symlink("/tmp", link) == 0);
    cu_error err = {0};
    CHECK_EQ_INT(resolve(scene, "outside/x.png", false, out, sizeof out, &err), 0);
    char want[900];
    snprintf(want, sizeof want, "%s/outside/x.png", dir);
    CHECK_STR(out, want);
    /* ".." after a link is taken on the text, not on the link's target. */
    CHECK_EQ_INT(resolve(scene, "outside/../x.png", false, out, sizeof out, &err), 0);
    snprintf(want, sizeof want, "%s/x.png", dir);
    CHECK_STR(out, want);
    unlink(link);
}

/* A bake writes a folder named after each cloud: a name cannot carry a path (scene_check.c). */
TEST(paths, cloud_names_cannot_carry_paths) {
    const char *bad[] = {"../x", "a/b", "/etc", ".hidden", "..", "", "a\\b", "x y"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        char *t = make_scene(NULL, NULL);
        char *at = strstr(t, "\"name\": \"c\"");
        char buf[8192];
        snprintf(buf, sizeof buf, "%.*s\"name\": \"%s\"%s", (int)(at - t), t, bad[i], at + strlen("\"name\": \"c\""));
        cu_error e = {0};
        cu_status st = load_mem(buf, &e);
        CHECK_MSG(st == CU_EXIT_INPUT, "cloud name '%s' accepted", bad[i]);
        CHECK_MSG(strstr(e.msg, "clouds[0].name"), "cloud name '%s': %s", bad[i], e.msg);
        free(t);
    }
}

/* ---- hostile output paths -------------------------------------------------------------------- */

/* No file or folder whose name contains ".tmp." is left anywhere under dir. */
static int count_temporaries(const char *dir) {
    DIR *d = opendir(dir);
    if (!d) return 0;
    int n = 0;
    struct dirent *de;
    while ((de = readdir(d))) {
        if (!strcmp(de->d_name, ".") || !strcmp(de->d_name, "..")) continue;
        if (strstr(de->d_name, ".tmp")) n++;
        char p[1200];
        snprintf(p, sizeof p, "%s/%s", dir, de->d_name);
        struct stat sb;
        if (lstat(p, &sb) == 0 && S_ISDIR(sb.st_mode)) n += count_temporaries(p);
    }
    closedir(d);
    return n;
}

/* A bad output path is bad input: exit 2 and "cumulus CMD: FLAG: PATH: why" on stderr,
 * found before any work (app/main.c, cu_cli_check_out). */
static void expect_out_refused(int rc, const char *cmd, const char *flag, const char *path, const char *why) {
    char want[1400];
    snprintf(want, sizeof want, "cumulus %s: %s: %s: %s", cmd, flag, path, why);
    CHECK_MSG(rc < 1000, "%s %s %s: killed by signal %d", cmd, flag, path, rc - 1000);
    CHECK_MSG(rc == 2, "%s %s %s: exit %d, expected 2; stderr: %s", cmd, flag, path, rc, g_err);
    CHECK_MSG(strstr(g_err, want) != NULL, "%s %s %s: stderr lacks '%s': %s", cmd, flag, path, want, g_err);
}

TEST(paths_cli, hostile_bake_out) {
    char scene[900];
    snprintf(scene, sizeof scene, "%s", tmp_path("out-scene.json"));
    char *s = make_scene(NULL, NULL);
    write_text(scene, s);
    free(s);
    /* a file where the folder should be */
    const char *file = tmp_path("a-file");
    write_text(file, "keep me");
    expect_out_refused(run_cli("bake", scene, "--out", file, NULL), "bake", "--out", file, "exists and is not a folder");
    char *back = cu_read_file(file, NULL, 0, NULL);
    CHECK_MSG(back && !strcmp(back, "keep me"), "bake --out FILE changed the file");
    free(back);
    /* a folder below a file */
    char below[800], why[900];
    snprintf(below, sizeof below, "%s/sub", file);
    snprintf(why, sizeof why, "%s is a file, not a folder", file);
    expect_out_refused(run_cli("bake", scene, "--out", below, NULL), "bake", "--out", below, why);
    /* /proc does not take new folders */
    expect_out_refused(run_cli("bake", scene, "--out", "/proc/cumulus-bake-out", NULL), "bake", "--out",
                       "/proc/cumulus-bake-out", "cannot create a folder in /proc: No such file or directory");
    expect_out_refused(run_cli("bake", scene, "--out", "/proc/self/status", NULL), "bake", "--out",
                       "/proc/self/status", "exists and is not a folder");
    /* a folder that does not exist yet (nested): created, the bake succeeds */
    const char *nested = tmp_path("new/nested/out");
    int rc = run_cli("bake", scene, "--out", nested, NULL);
    CHECK_MSG(rc == 0, "bake --out new/nested/out: exit %d: %s", rc, g_err);
    char man[900];
    snprintf(man, sizeof man, "%s/manifest.json", nested);
    struct stat sb;
    CHECK_MSG(stat(man, &sb) == 0, "no %s", man);
    /* a read-only folder (skipped as root: root writes anyway) */
    if (geteuid() != 0) {
        const char *ro = tmp_path("readonly");
        cu_mkdirs(ro, NULL);
        chmod(ro, 0555);
        char in[900];
        snprintf(in, sizeof in, "%s/out", ro);
        expect_out_refused(run_cli("bake", scene, "--out", in, NULL), "bake", "--out", in, "cannot create a folder in");
        chmod(ro, 0755);
    }
    CHECK_EQ_INT(count_temporaries(cu_test_tmpdir()), 0);
}

/* A bake refused after it started (a cloud's settings are checked as the cloud comes up) leaves no
 * empty folder: neither the cloud's nor the output folder it created (app/cmd_bake.c). */
TEST(paths_cli, refused_bake_leaves_no_empty_folder) {
    char *s = make_scene(NULL, NULL);
    char *at = strstr(s, "\"position\": [0, 1500, 0]");
    CHECK(at != NULL);
    if (!at) return;
    memcpy(at, "\"position\": [0,   -5, 0]", strlen("\"position\": [0, 1500, 0]"));
    char scene[900];
    snprintf(scene, sizeof scene, "%s", tmp_path("below-ground.json"));
    write_text(scene, s);
    free(s);
    const char *fresh = tmp_path("refused/nested/out");
    int rc = run_cli("bake", scene, "--out", fresh, NULL);
    CHECK_MSG(rc == 2 && strstr(g_err, "the under view needs the centre above the ground"), "exit %d: %s", rc, g_err);
    struct stat sb;
    CHECK_MSG(stat(tmp_path("refused"), &sb) != 0, "a refused bake left %s", tmp_path("refused"));
    const char *existing = tmp_path("refused-existing");
    cu_mkdirs(existing, NULL);
    write_text(tmp_path("refused-existing/keep.txt"), "mine");
    rc = run_cli("bake", scene, "--out", existing, NULL);
    CHECK_EQ_INT(rc, 2);
    char cloud[900];
    snprintf(cloud, sizeof cloud, "%s/cloud_0_c", existing);
    CHECK_MSG(stat(cloud, &sb) != 0, "a refused bake left the empty %s", cloud);
    CHECK_MSG(stat(tmp_path("refused-existing/keep.txt"), &sb) == 0, "the bake removed a file it did not write");
}

TEST(paths_cli, hostile_render_out) {
    char scene[900]; /* tmp_path's buffers are reused */
    snprintf(scene, sizeof scene, "%s", tmp_path("render-scene.json"));
    char *s = make_scene(NULL, NULL);
    write_text(scene, s);
    free(s);
#define RENDER_TO(path) run_cli("render", scene, "--eye", "-3000,50,0", "--look", "0,1500,0", "--size", "8x6", \
                                "--mode", "volume", "--out", (path), NULL)
    const char *dir = tmp_path("render-dir");
    cu_mkdirs(dir, NULL);
    expect_out_refused(RENDER_TO(dir), "render", "--out", dir, "is a folder, not a file");
    char why[900];
    snprintf(why, sizeof why, "the folder %s does not exist", tmp_path("no/such/dir"));
    expect_out_refused(RENDER_TO(tmp_path("no/such/dir/frame.png")), "render", "--out", tmp_path("no/such/dir/frame.png"),
                       why);
    expect_out_refused(RENDER_TO("/proc/cumulus-frame.png"), "render", "--out", "/proc/cumulus-frame.png",
                       "cannot create a file in /proc: No such file or directory");
    const char *file = tmp_path("plain-file");
    write_text(file, "keep me");
    char below[800];
    snprintf(below, sizeof below, "%s/frame.png", file);
    snprintf(why, sizeof why, "%s is not a folder", file);
    expect_out_refused(RENDER_TO(below), "render", "--out", below, why);
    char *back = cu_read_file(file, NULL, 0, NULL);
    CHECK_MSG(back && !strcmp(back, "keep me"), "render changed the file");
    free(back);
    struct stat sb;
    CHECK_MSG(stat(tmp_path("no/such/dir/frame.png"), &sb) != 0, "a half-written frame exists");
    /* --float is checked too, before the PNG is written */
    int rc = run_cli("render", scene, "--eye", "-3000,50,0", "--look", "0,1500,0", "--size", "8x6", "--mode", "volume",
                     "--out", tmp_path("f.png"), "--float", tmp_path("no/such/p"), NULL);
    snprintf(why, sizeof why, "the folder %s does not exist", tmp_path("no/such"));
    expect_out_refused(rc, "render", "--float", tmp_path("no/such/p"), why);
    CHECK_MSG(stat(tmp_path("f.png"), &sb) != 0, "render wrote --out although --float was refused");
    /* and a good one works */
    rc = RENDER_TO(tmp_path("frame.png"));
    CHECK_MSG(rc == 0, "render --out frame.png: exit %d: %s", rc, g_err);
    CHECK_EQ_INT(count_temporaries(cu_test_tmpdir()), 0);
#undef RENDER_TO
}

/* The other commands that write: play --out / --junit, report --out, demo --out / --cache. */
TEST(paths_cli, hostile_out_of_play_report_demo) {
    char file[900];
    snprintf(file, sizeof file, "%s", tmp_path("out-file"));
    write_text(file, "keep me");
    char script[1024], below[1000], why[1100];
    snprintf(script, sizeof script, "%s/assets/scripts/valley.json", CUMULUS_SOURCE_DIR);
    snprintf(below, sizeof below, "%s/x", file);
    snprintf(why, sizeof why, "%s is a file, not a folder", file);
    expect_out_refused(run_cli("play", script, "--out", file, NULL), "play", "--out", file, "exists and is not a folder");
    snprintf(why, sizeof why, "the folder %s does not exist", tmp_path("no/such"));
    expect_out_refused(run_cli("play", script, "--junit", tmp_path("no/such/j.xml"), NULL), "play", "--junit",
                       tmp_path("no/such/j.xml"), why);
    expect_out_refused(run_cli("report", "--out", file, "--quick", NULL), "report", "--out", file,
                       "exists and is not a folder");
    snprintf(why, sizeof why, "%s is a file, not a folder", file);
    expect_out_refused(run_cli("demo", "--out", below, NULL), "demo", "--out", below, why);
    expect_out_refused(run_cli("demo", "--out", tmp_path("demo-ok"), "--cache", file, NULL), "demo", "--cache", file,
                       "exists and is not a folder");
    char *back = cu_read_file(file, NULL, 0, NULL);
    CHECK_MSG(back && !strcmp(back, "keep me"), "a refused command changed the file");
    free(back);
}

/* ---- the memory budget of a bake (--memory-limit) ---------------------------------------------- */

TEST(limits_cli, bake_memory_limit) {
    const char *scene = tmp_path("mem.json");
    char *s = make_scene(NULL, NULL);
    write_text(scene, s);
    free(s);
    const char *out = tmp_path("mem-out");
    expect(run_cli("bake", scene, "--out", out, "--memory-limit", "1K", NULL), 2, "--memory-limit: cloud 'c' needs about",
           "--memory-limit 1K");
    struct stat sb;
    CHECK_MSG(stat(out, &sb) != 0, "a bake refused for memory created %s", out);
    expect(run_cli("bake", scene, "--out", out, "--memory-limit", "lots", NULL), 2, "--memory-limit: 'lots' is not a size",
           "--memory-limit lots");
    expect(run_cli("bake", scene, "--out", out, "--memory-limit", "0", NULL), 2, "--memory-limit", "--memory-limit 0");
    expect(run_cli("bake", scene, "--out", out, "--memory-limit", "-5M", NULL), 2, "--memory-limit", "--memory-limit -5M");
    expect(run_cli("bake", scene, "--out", out, "--memory-limit", NULL), 2, "--memory-limit", "--memory-limit (no value)");
    int rc = run_cli("bake", scene, "--out", out, "--memory-limit", "1G", NULL);
    CHECK_MSG(rc == 0, "--memory-limit 1G: exit %d: %s", rc, g_err);
    /* The largest settings are refused from the estimate alone, at once and before allocating. */
    const char *big = tmp_path("mem-big.json");
    s = make_scene("\"voxels\": 512", NULL);
    write_text(big, s);
    free(s);
    double t0 = cu_wall_seconds();
    expect(run_cli("bake", big, "--out", tmp_path("mem-big-out"), "--resolution", "4096", "--views", "1024",
                   "--memory-limit", "512M", NULL),
           2, "more than the budget of 512.0 MiB", "max settings, 512M");
    CHECK_MSG(cu_wall_seconds() - t0 < 20.0, "the refusal took %.1f s (it must come before the work)", cu_wall_seconds() - t0);
    CHECK_MSG(stat(tmp_path("mem-big-out"), &sb) != 0, "a refused bake created its output folder");
}
