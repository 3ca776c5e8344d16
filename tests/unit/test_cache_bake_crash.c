/* test_cache_bake_crash.c — kill -9 in the middle of `cumulus bake --cache` (docs/caches.md §5,
 * docs/reliability.md "kill -9"), through the CLI whatever cache layout the bake uses.
 *
 * N times (50; CU_BAKE_KILLS overrides), each with a new sun direction so every cloud must be
 * baked: a reference bake without cache gives the expected files; start `cumulus bake SCENE --out
 * OUT --cache CACHE`, SIGKILL it at a random moment within the time a whole bake takes, and
 * restart it to completion: it must exit 0, print no corruption, count every cloud as a hit or a
 * miss, and leave OUT byte-identical to the reference; one more run of the unchanged scene must be
 * all cache hits (it bakes nothing).
 * The binary comes from CUMULUS_BIN (set by module.cmake), else ./cumulus. */
#include "tests/test.h"

#include <cjson/cJSON.h>
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "core/util.h"

static const char *bin(void) { return cu_test_cumulus_bin(); }

static const char *SCENE =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, %.3f]},\n"
    " \"bake\": {\"views\": 3, \"resolution\": 24, \"voxels\": 20, \"orders\": 2, \"pattern_radius\": 2},\n"
    " \"clouds\": [\n"
    "  {\"name\": \"a\", \"position\": [0, 1500, 0], \"extinction\": 0.010,\n"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2}]},\n"
    "  {\"name\": \"b\", \"position\": [900, 1600, 0], \"extinction\": 0.012,\n"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [300, 200, 300], \"density_center\": 1, \"density_surface\": 0.3}]},\n"
    "  {\"name\": \"c\", \"position\": [0, 1400, 900], \"extinction\": 0.008,\n"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [500, 250, 350], \"density_center\": 0.8, \"density_surface\": 0.2}]}],\n"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0], \"fov\": 60}}\n";
#define CLOUDS 3

static int run(const char *args, char **out, char **err) { return cu_test_run_cumulus(args, out, err); }

/* Files of ref missing or different in out (one folder level below the root, like a bake). */
static int compare_trees(const char *ref, const char *out, int depth, char *first_bad, size_t cap) {
    DIR *dh = opendir(ref);
    if (!dh) return 1;
    int bad = 0;
    struct dirent *de;
    while ((de = readdir(dh))) {
        if (de->d_name[0] == '.') continue;
        char a[2048], b[2048];
        snprintf(a, sizeof a, "%s/%s", ref, de->d_name);
        snprintf(b, sizeof b, "%s/%s", out, de->d_name);
        struct stat sb;
        if (stat(a, &sb) != 0) continue;
        if (S_ISDIR(sb.st_mode)) {
            if (depth > 0) bad += compare_trees(a, b, depth - 1, first_bad, cap);
            continue;
        }
        size_t na = 0, nb = 0;
        char *da = cu_read_file(a, &na, 1 << 26, NULL), *db = cu_read_file(b, &nb, 1 << 26, NULL);
        if (!da || !db || na != nb || memcmp(da, db, na) != 0) {
            if (!bad && first_bad && !first_bad[0]) snprintf(first_bad, cap, "%s", b);
            bad++;
        }
        free(da);
        free(db);
    }
    closedir(dh);
    return bad;
}

static bool cache_counts(const char *json, int *hits, int *misses) {
    cJSON *o = json ? cJSON_Parse(json) : NULL;
    const cJSON *c = o ? cJSON_GetObjectItemCaseSensitive(o, "cache") : NULL;
    const cJSON *h = c ? cJSON_GetObjectItemCaseSensitive(c, "hits") : NULL;
    const cJSON *m = c ? cJSON_GetObjectItemCaseSensitive(c, "misses") : NULL;
    bool ok = cJSON_IsNumber(h) && cJSON_IsNumber(m);
    if (ok) {
        *hits = h->valueint;
        *misses = m->valueint;
    }
    cJSON_Delete(o);
    return ok;
}

static void rm_rf(const char *p) {
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", p);
    CHECK(system(cmd) == 0);
}

TEST(cache_bake_crash, kill9_during_bake_50_times) {
    if (access(bin(), X_OK) != 0) {
        CHECK_MSG(false, "no cumulus binary at %s (set CUMULUS_BIN)", bin());
        return;
    }
    const char *t = cu_test_tmpdir();
    char scene[1024], ref[1024], out[1024], cache[1024], args[4096];
    snprintf(scene, sizeof scene, "%s/bk_scene.json", t);
    snprintf(ref, sizeof ref, "%s/bk_ref", t);
    snprintf(out, sizeof out, "%s/bk_out", t);
    snprintf(cache, sizeof cache, "%s/bk_cache", t);
    const char *kn = getenv("CU_BAKE_KILLS");
    int kills = kn ? atoi(kn) : 50;
    const char *se = getenv("CU_CRASH_SEED");
    unsigned seed = se ? (unsigned)strtoul(se, NULL, 10) : (unsigned)time(NULL);
    srand(seed);
    int killed = 0, finished_first = 0, identical = 0, rebaked = 0, all_hits = 0;
    double whole_sum = 0;
    for (int k = 0; k < kills; k++) {
        /* A new sun direction each time changes every cloud's hash: the killed bake has work. */
        char text[4096];
        snprintf(text, sizeof text, SCENE, 0.2 + 0.01 * k);
        CHECK(cu_write_file_atomic(scene, text, strlen(text), NULL) == 0);
        rm_rf(ref);
        double t0 = cu_wall_seconds();
        snprintf(args, sizeof args, "bake %s --out %s --threads 1", scene, ref);
        char *err = NULL;
        int rc = run(args, NULL, &err);
        double whole = cu_wall_seconds() - t0;
        whole_sum += whole;
        CHECK_MSG(rc == 0, "reference bake %d: exit %d: %s", k, rc, err ? err : "");
        free(err);
        if (rc != 0) return;
        pid_t pid = fork();
        if (pid == 0) {
            int fd = open("/dev/null", O_WRONLY);
            if (fd >= 0) {
                dup2(fd, 1);
                dup2(fd, 2);
            }
            execl(bin(), bin(), "bake", scene, "--out", out, "--cache", cache, "--threads", "1", (char *)NULL);
            _exit(127);
        }
        CHECK(pid > 0);
        if (pid <= 0) return;
        cu_test_sleep_ms((double)(rand() % 1000) / 1000.0 * whole * 1e3);
        kill(pid, SIGKILL);
        int status = 0;
        waitpid(pid, &status, 0);
        if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) killed++;
        else if (WIFEXITED(status) && WEXITSTATUS(status) == 0) finished_first++;
        else CHECK_MSG(false, "kill %d: the bake exited with %d before the kill", k, status);
        /* Restart: completes, no corruption, every cloud accounted for, files as the reference. */
        char *o = NULL;
        err = NULL;
        snprintf(args, sizeof args, "bake %s --out %s --cache %s --threads 1 --json", scene, out, cache);
        rc = run(args, &o, &err);
        int hits = -1, misses = -1;
        CHECK_MSG(rc == 0, "kill %d: restart exit %d: %s", k, rc, err ? err : "");
        CHECK_MSG(cache_counts(o, &hits, &misses) && hits + misses == CLOUDS, "kill %d: cache %d + %d", k, hits, misses);
        CHECK_MSG(!err || !strstr(err, "corrupt"), "kill %d: restart found corruption: %s", k, err);
        char first_bad[2048] = "";
        int bad = compare_trees(ref, out, 1, first_bad, sizeof first_bad);
        CHECK_MSG(bad == 0, "kill %d: %d files differ from the reference (first %s)", k, bad, first_bad);
        if (rc == 0 && bad == 0) identical++;
        if (misses > 0) rebaked += misses;
        free(o);
        free(err);
        /* The unchanged scene again bakes nothing. */
        o = NULL;
        rc = run(args, &o, NULL);
        CHECK_MSG(rc == 0 && cache_counts(o, &hits, &misses) && hits == CLOUDS && misses == 0,
                  "kill %d: second run: exit %d, %d hits, %d misses", k, rc, hits, misses);
        if (rc == 0 && hits == CLOUDS && misses == 0) all_hits++;
        free(o);
    }
    printf("cache_bake_crash: seed %u: %d kill -9 during bake (%d killed mid-bake, %d had finished), %d restarts "
           "complete and byte-identical to the reference, %d of %d clouds rebaked by the restarts, %d/%d second "
           "runs all hits (a whole bake takes %.0f ms on average)\n",
           seed, kills, killed, finished_first, identical, rebaked, kills * CLOUDS, all_hits, kills,
           whole_sum / (kills > 0 ? kills : 1) * 1e3);
    CHECK_EQ_INT(identical, kills);
    CHECK_EQ_INT(all_hits, kills);
    CHECK_MSG(killed >= kills / 2, "only %d of %d kills landed inside a bake", killed, kills);
}
