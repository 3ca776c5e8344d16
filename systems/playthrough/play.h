/* play.h — the playthrough runner: a script (script.h) played against a host, frame by frame on a
 * fixed time step, with its assertions checked and reported (docs/contract.md §6 `cumulus play`).
 *
 * The runner knows nothing about GL or the ECS. It talks to a small host interface: load a scene,
 * apply an action, step the world by dt, render a frame (the presented 8-bit image and, when asked,
 * the clouds alone as premultiplied linear RGBA), query a metric by name, count pending bakes, say
 * whether clouds can be drawn at all. The real host is the renderer (play_host_gl.c, `cumulus
 * play`); tests drive the runner with a CPU test double. Script time is the frame index × step,
 * never the wall clock, so a run is deterministic whenever the host is; `wait_bakes` holds script
 * time while the host finishes its bakes (wall-clock timeout), so asynchronous bakes cannot make
 * frames differ between runs or thread counts.
 *
 * Assertions and what they measure (docs/playthrough.md has the formulas):
 *   image       frame vs golden PNG: mae = mean |Δ| over RGB of the 8-bit sRGB values / 255
 *               (≤ max), or psnr = 10·log10(1/mse) dB over the same values (≥ min);
 *   no_popping  over consecutive frame pairs in [t, until] where the camera moved: the mean |Δ|
 *               of the clouds-alone image (premultiplied RGBA clamped to [0,1]) over the pixels
 *               where either frame has cloud alpha > 1/255, at least 2% of the frame (or the mae
 *               of the whole 8-bit frame with "pixels": "frame"); largest value ≤ max_change,
 *               and/or largest spike ratio (a pair's change / median of its 4 neighbours) ≤
 *               max_ratio;
 *   bakes_done  the host reports no pending bake at t;
 *   frame_time  the host's step + render, thread CPU time (or wall), max or mean ≤ max_ms;
 *   metric      host metric NAME at t compared with a threshold.
 * An assertion that cannot be measured because the host draws no clouds (no cloud runtime) is
 * UNAVAILABLE: it does not pass, it is reported as such, and the exit code is 1 — never a silent
 * pass.
 */
#ifndef CU_PLAY_H
#define CU_PLAY_H

#include <stdbool.h>
#include <stdint.h>

#include "core/image.h"
#include "core/log.h"
#include "playthrough/script.h"
#include "scene/scene.h"

typedef struct cu_play_view {
    double eye[3], look[3];
    double fov;       /* vertical degrees */
    int width, height;
} cu_play_view;

/* One rendered frame. The runner allocates the buffers; the host fills them. */
typedef struct cu_play_frame {
    int width, height;
    uint8_t *rgba8;   /* presented frame: straight sRGB RGBA, row 0 on top (w·h·4) */
    bool want_clouds; /* fill `clouds` this frame */
    cu_image clouds;  /* clouds alone: premultiplied linear RGBA over transparent black */
} cu_play_frame;

/* Metric query answers. */
enum { CU_PLAY_METRIC_UNKNOWN = 0, CU_PLAY_METRIC_OK = 1, CU_PLAY_METRIC_UNAVAILABLE = -1 };

typedef struct cu_play_host {
    void *user;
    const char *name;
    /* Take a copy of the scene (the runner keeps its own). */
    cu_status (*load)(void *user, const cu_scene *scene, cu_error *err);
    /* Apply an action step (the host usually calls cu_play_apply_action on its scene copy). */
    cu_status (*apply)(void *user, const cu_play_script *s, const cu_play_step *st, cu_error *err);
    /* Advance the world by dt seconds (dt = 0: only poll, e.g. drain finished bakes). */
    cu_status (*step)(void *user, double dt, cu_error *err);
    cu_status (*render)(void *user, const cu_play_view *v, cu_play_frame *f, cu_error *err);
    /* CU_PLAY_METRIC_OK and *value, UNKNOWN (no such metric) or UNAVAILABLE (e.g. no clouds). */
    int (*metric)(void *user, const char *name, double *value);
    /* Bakes not finished yet; < 0: the host cannot tell. */
    int (*bakes_pending)(void *user);
    /* Whether clouds are drawn at all; if not, a reason in why. */
    bool (*clouds_available)(void *user, char *why, size_t cap);
    void (*unload)(void *user);
} cu_play_host;

typedef enum cu_play_outcome { CU_PLAY_PASSED = 0, CU_PLAY_FAILED = 1, CU_PLAY_UNAVAILABLE = 2 } cu_play_outcome;

/* One assertion's result (one JUnit test case). */
typedef struct cu_play_item {
    int step;                 /* index into the script's steps */
    char name[96];
    char kind[24];
    char where[600];
    cu_play_outcome outcome;
    double measured, threshold;
    double at_t;              /* script time of the measurement (worst frame for intervals) */
    char message[768];        /* "step 'x' (no_popping) at f.json:3:5: expected ..., measured ..." */
    double seconds;           /* wall time spent measuring */
} cu_play_item;

typedef struct cu_play_report {
    char script[128];
    cu_play_item *items;
    int count;
    int passed, failed, unavailable;
    int frames;
    double wall_s;
    double frame_cpu_ms_max, frame_cpu_ms_mean, frame_wall_ms_max, frame_wall_ms_mean;
    bool clouds_available;
    char clouds_why[256];
    int screenshots;
    char screenshot_files[64][128]; /* names written into out_dir (first 64) */
} cu_play_report;

typedef void (*cu_play_frame_fn)(void *user, int frame, int frames, double t, const cu_play_frame *f);

typedef struct cu_play_desc {
    const cu_play_script *script;
    const cu_play_host *host;
    const char *out_dir;      /* screenshots (NAME.png); NULL: none written */
    const char *frames_dir;   /* every frame as frame_NNNNN.png; NULL: none */
    bool update_goldens;      /* write each image assertion's frame as its golden (passes) */
    cu_play_frame_fn on_frame;/* called after every frame (progress, contact sheets) */
    void *on_frame_user;
} cu_play_desc;

/* Play the script. Returns 0 when it ran to the end (the verdict is in r), CU_EXIT_INPUT for a
 * run-time script error (err names the step and its position) or CU_EXIT_IO. Release r with
 * cu_play_report_free. */
cu_status cu_play_run(const cu_play_desc *d, cu_play_report *r, cu_error *err);
void cu_play_report_free(cu_play_report *r);
/* docs/contract.md §6.3: 0 when every assertion passed, else 1. */
int cu_play_exit_code(const cu_play_report *r);
/* "play: NAME: P passed, F failed, U unavailable, N frames in S s" (+ the reason for U). */
void cu_play_summary(const cu_play_report *r, char *buf, size_t cap);

/* JUnit XML: one <testsuite> named after the script, one <testcase> per assertion, failed and
 * unavailable ones carry <failure type="failed|unavailable" message="...">. Written atomically. */
cu_status cu_play_write_junit(const cu_play_report *r, const char *path, cu_error *err);

/* Image metrics over 8-bit RGBA (alpha ignored): mean |Δ|/255 over RGB and PSNR in dB (inf when
 * equal). */
double cu_play_image_mae(const uint8_t *a, const uint8_t *b, int w, int h);
double cu_play_image_psnr(const uint8_t *a, const uint8_t *b, int w, int h);
/* The no_popping change of two clouds-alone images (see above); *pixels = cloud pixels counted. */
double cu_play_cloud_change(const cu_image *a, const cu_image *b, long *pixels);

#endif
