/* nerfcl train / render / eval: the options parsed and the application
 * layer's trainer and renderer (src/app/trainer.c, render.c) driven, what
 * they say printed. */
#include <dirent.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include <pthread.h>
#include "nerfcl/dist.h"
#include "../cl/cl_ctx.h"
#include "nerfcl/scene.h"
#include "../app/render.h"
#include "../app/cameras.h"
#include "../app/run_config.h"
#include "../app/trainer.h"

int nc_cmd_train(int argc, char **argv);
int nc_cmd_render(int argc, char **argv);
int nc_cmd_eval(int argc, char **argv);

static void usage_train(FILE *f)
{
    fprintf(f,
            "usage: nerfcl train DATA --out RUN [--preset paper|small] [--config FILE.json]\n"
            "                    [--set KEY=VALUE]... [--iters N | --minutes M] [--downscale N]\n"
            "                    [--holdout N] [--seed S] [--steps N] [--bkgd white|black|random] [--snapshots M,M,...]\n"
            "                    [--ndc on|off|auto] [--scene-kind object|forward|unbounded|auto]\n"
            "                    [--device D|ref|D,D,...|all]\n"
            "                    [--refine-cameras on|off|auto] [--perturb-cameras DEG,TRANS,FOCAL]\n"
            "                    [--view [--port P] [--host ADDR]]\n"
            "       nerfcl train --resume RUN [--minutes M] [--steps N] [--device D|ref]\n"
            "--view serves the viewer's page (nerfcl view) while training, at http://127.0.0.1:P/ (7007;\n"
            "0: any free port): at most one render between two steps, the run bit-identical to one without;\n"
            "--iters sets the schedule's length, --steps how many to run now (then a checkpoint),\n"
            "--minutes a wall-clock budget; --resume continues a run exactly where it stopped;\n"
            "--snapshots 1,3,10 also saves the run as it is at those minutes (RUN/snap_<M>min/);\n"
            "--scene-kind: the capture's kind is read from its cameras and images (printed with the\n"
            "reason): object (transparent backgrounds: a box around it), forward (all cameras within\n"
            "45 degrees of one direction: NDC rays), unbounded (opaque, from around: contraction);\n"
            "--ndc auto uses NDC rays for forward-facing captures;\n"
            "--refine-cameras on learns a pose correction per view and one focal scale while training (auto:\n"
            "on for poses from structure from motion (a COLMAP model, poses_bounds.npy), off for a renderer's\n"
            "exact ones); --perturb-cameras 2,0.05,0.1 is its controlled test (every camera turned, moved and\n"
            "its focal scaled; errors printed at the end);\n"
            "--holdout 8 holds out every 8th image of a capture without split files (0: none);\n"
            "--device 0:0,0:1 (or all) trains on several devices at once, one rank each; mpirun -n N\n"
            "nerfcl train ... runs N ranks: either way each rank renders whole passes of the batch\n"
            "(--set chunk=R rays each) and the result is a plain run's with the same settings, bit for bit.\n"
            "Any config field can be set with --set or a JSON file; RUN/config.json records them.\n"
            "presets (%s/*.json; --preset FILE.json for your own):\n", nc_preset_dir());
    const char *names[] = {"paper", "small", "fast", "preview"};
    for (int i = 0; i < 4; i++) {
        nc_run_config rc;
        if (nc_run_preset(names[i], &rc) == NC_OK)
            fprintf(f, "  %-8s %s\n", names[i], rc.description);
    }
    DIR *d = opendir(nc_preset_dir());
    struct dirent *e;
    while (d && (e = readdir(d))) {
        size_t L = strlen(e->d_name);
        if (L < 6 || strcmp(e->d_name + L - 5, ".json"))
            continue;
        char nm[256];
        snprintf(nm, sizeof nm, "%.*s", (int)(L - 5), e->d_name);
        int known = 0;
        for (int i = 0; i < 4; i++)
            known |= !strcmp(nm, names[i]);
        nc_run_config rc;
        if (!known && nc_run_preset(nm, &rc) == NC_OK)
            fprintf(f, "  %-8s %s\n", nm, rc.description);
    }
    if (d)
        closedir(d);
}

static int one_of(const char *v, const char *opt, const char *const *names, int n, int *out)
{
    for (int k = 0; k < n; k++)
        if (!strcmp(v, names[k])) {
            *out = k;
            return 1;
        }
    fprintf(stderr, "nerfcl train: %s must be ", opt);
    for (int k = 0; k < n; k++)
        fprintf(stderr, "%s%s", names[k], k + 2 < n ? ", " : k + 1 < n ? " or " : "");
    fprintf(stderr, ", not '%s'\n", v);
    return 0;
}

typedef struct {
    int tty;
    double last;
} progress_state;

/* the progress line, twice a second on a terminal, every 5 s otherwise */
static void on_progress(void *user, const nc_train_progress *p)
{
    progress_state *ps = user;
    if (p->elapsed - ps->last < (ps->tty ? 0.5 : 5.0) && p->done != p->stop)
        return;
    ps->last = p->elapsed;
    char bar[21], vtxt[32] = "-", vwtxt[64] = "", line[512]; /* "-" until the first held-out evaluation */
    int fill = (int)(20.0 * (p->budget > 0 ? p->elapsed / p->budget : (double)p->done / p->iters));
    for (int b = 0; b < 20; b++)
        bar[b] = b < fill ? '#' : '.';
    bar[20] = 0;
    if (!isnan(p->val_psnr))
        snprintf(vtxt, sizeof vtxt, "%.2f dB", p->val_psnr);
    if (p->viewer)
        snprintf(vwtxt, sizeof vwtxt, "  view %ld frames %.0f%%", p->view_frames, 100.0 * p->view_frac);
    snprintf(line, sizeof line, "[%s] it %ld/%ld  %.2f it/s  %.0f rays/s  loss %.5f  psnr %.2f  val %s  %.0fs  eta %.0fs%s",
             bar, p->done, p->iters, p->its, p->rays_per_s, p->loss, p->psnr, vtxt, p->elapsed, p->eta > 0 ? p->eta : 0,
             vwtxt);
    nc_cli_progress(line);
}

/* one rank's run (or the only one's): rank 0 speaks for the run, the
 * others train quietly */
static int train_rank(nc_train_opts *op)
{
    nc_train_opts o = *op;
    nc_dist *d = o.dist;
    int quiet = d && d->rank > 0;
    nc_app_out out = quiet ? (nc_app_out){NULL, NULL, NULL} : nc_cli_out("nerfcl");
    progress_state ps = {nc_cli_is_tty(), 0};
    nc_trainer *t;
    nc_status s = nc_trainer_open(&o, &out, quiet ? NULL : on_progress, &ps, &t);
    if (s != NC_OK) { /* every rank has the same failure (the ranks agree on it at the start) */
        nc_trainer_close(t);
        return quiet ? (s == NC_ERR_NUMERIC ? 3 : 2) : nc_cli_fail("nerfcl", s);
    }
    int more = 1, code = 0;
    while (more && (s = nc_trainer_step(t, &more)) == NC_OK)
        ;
    if (s != NC_OK && d && d->size > 1 && s != NC_ERR_NUMERIC) {
        /* a failure of this rank's own (a numeric stop is every rank's):
         * the others would wait for it forever */
        char cmd[32];
        snprintf(cmd, sizeof cmd, "nerfcl: rank %d", d->rank);
        nc_cli_fail(cmd, s);
        d->abort(d, 2);
    }
    if (s != NC_OK)
        code = quiet ? (s == NC_ERR_NUMERIC ? 3 : 2) : nc_cli_fail("nerfcl", s);
    if (!quiet)
        nc_cli_progress_end();
    nc_status f = nc_trainer_finish(t, s);
    if (f != NC_OK && !quiet) {
        int c2 = nc_cli_fail("nerfcl", f);
        code = code ? code : c2;
    }
    nc_trainer_close(t);
    return code;
}

typedef struct {
    nc_train_opts o;
    char spec[256];
    int code;
} device_rank;

static void *device_thread(void *p)
{
    device_rank *r = p;
    r->o.device = r->spec;
    nc_dist_threads_enter(r->o.dist);
    r->code = train_rank(&r->o);
    nc_dist_threads_leave(r->o.dist);
    return NULL;
}

/* one rank per device: threads of this process meeting in the same
 * ordered reduction as MPI's ranks (src/dist/dist_threads.c) */
static int train_devices(const nc_train_opts *o)
{
    if (o->dist) {
        fprintf(stderr, "nerfcl train: --device %s: several devices under mpirun is not supported (one device a rank)\n",
                o->device);
        return 2;
    }
    char specs[16][256];
    int n = 0;
    if (!strcmp(o->device, "all")) {
        char all[16][16];
        n = nc_cl_device_specs(all, 16);
        for (int k = 0; k < n; k++)
            snprintf(specs[k], sizeof specs[k], "%s", all[k]);
        if (n == 0) {
            fprintf(stderr, "nerfcl train: --device all: no OpenCL device found\n");
            return 2;
        }
    } else
        for (const char *p = o->device; *p && n < 16;) {
            size_t l = strcspn(p, ",");
            if (l == 0 || l >= sizeof specs[0]) {
                fprintf(stderr, "nerfcl train: --device %s: a list of devices like 0:0,0:1 (or all)\n", o->device);
                return 2;
            }
            memcpy(specs[n], p, l);
            specs[n++][l] = 0;
            p += l + (p[l] == ',');
        }
    printf("devices: %d (%s), one rank each, gradients reduced in pass order\n", n, o->device);
    /* (the duplicate check below compares the specs as written: "0:0" and a name naming the same device are not
       caught, and overlap on it) */
    nc_dist *ranks[16];
    device_rank *r = calloc((size_t)n, sizeof *r);
    pthread_t th[16];
    int shared_device = 0; /* a device listed twice: its ranks take turns */
    for (int a = 0; a < n; a++)
        for (int b = a + 1; b < n; b++)
            shared_device |= !strcmp(specs[a], specs[b]);
    if (!r || nc_dist_threads(n, shared_device, ranks) != NC_OK) {
        fprintf(stderr, "nerfcl train: out of host memory\n");
        free(r);
        return 2;
    }
    int started = 0, code = 0;
    for (int k = 0; k < n; k++) {
        r[k].o = *o;
        r[k].o.dist = ranks[k];
        memcpy(r[k].spec, specs[k], sizeof r[k].spec);
        if (pthread_create(&th[k], NULL, device_thread, &r[k]) != 0) {
            fprintf(stderr, "nerfcl train: cannot start a thread for device %s\n", specs[k]);
            ranks[k]->abort(ranks[k], 2);
        }
        started++;
    }
    for (int k = 0; k < started; k++) {
        pthread_join(th[k], NULL);
        code = code ? code : r[k].code;
        ranks[k]->close(ranks[k]);
    }
    free(r);
    return code;
}

int nc_cmd_train(int argc, char **argv)
{
    nc_train_opts o;
    nc_train_defaults(&o);
    const char *sets[64], *snapshots = NULL;
    static const char *const on_off_auto[] = {"on", "off", "auto"};
    const char *cmd = "nerfcl train";
    int n_sets = 0, ok = 1;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        int k;
#define OPT(name) (strcmp(a, name) == 0 && v && (i++, 1))
        if (OPT("--out"))
            o.out = v;
        else if (OPT("--preset"))
            o.preset = v;
        else if (OPT("--config"))
            o.config = v;
        else if (OPT("--set") && n_sets < 64)
            sets[n_sets++] = v;
        else if (OPT("--iters"))
            ok = nc_cli_int(cmd, a, v, 1, 100000000, &o.iters);
        else if (OPT("--steps"))
            ok = nc_cli_int(cmd, a, v, 1, 100000000, &o.steps);
        else if (OPT("--minutes"))
            ok = nc_cli_real(cmd, a, v, 0, 1e6, &o.minutes);
        else if (OPT("--downscale"))
            ok = nc_cli_int(cmd, a, v, 1, 64, &o.downscale);
        else if (OPT("--holdout"))
            ok = nc_cli_int(cmd, a, v, 0, 1000000, &o.holdout);
        else if (OPT("--seed")) {
            char *e;
            o.seed = strtoll(v, &e, 10);
            if (!*v || *e || o.seed < 0 || o.seed == LLONG_MAX) {
                fprintf(stderr, "%s: --seed %s: a whole number, 0..2^63-2\n", cmd, v);
                return 2;
            }
        }
        else if (OPT("--device"))
            o.device = v;
        else if (OPT("--resume"))
            o.resume = v;
        else if (OPT("--ndc") || OPT("--refine-cameras")) {
            if (!one_of(v, a, on_off_auto, 3, &k))
                return 2;
            *(a[2] == 'n' ? &o.ndc : &o.refine) = k == 2 ? -1 : !k; /* on 1, off 0, auto -1 */
        } else if (OPT("--scene-kind")) {
            o.kind = nc_scene_kind_from_name(v);
            if (o.kind < 0) {
                fprintf(stderr, "nerfcl train: --scene-kind must be object, forward, unbounded or auto, not '%s'\n", v);
                return 2;
            }
        } else if (OPT("--perturb-cameras")) {
            double pr = -1, pt = -1, pf = -1;
            if (sscanf(v, "%lf,%lf,%lf", &pr, &pt, &pf) != 3 || !(pr >= 0 && pr < 90 && pt >= 0 && pf > -0.5)) {
                fprintf(stderr, "nerfcl train: --perturb-cameras takes DEGREES,TRANSLATION,FOCAL like 2,0.05,0.1 "
                        "(got '%s')\n", v);
                return 2;
            }
            o.perturb = 1, o.perturb_deg = pr, o.perturb_trans = pt, o.perturb_focal = pf;
        } else if (OPT("--snapshots"))
            snapshots = v;
        else if (OPT("--bkgd")) {
            static const char *const bg[] = {"white", "black", "random"};
            if (!one_of(v, a, bg, 3, &k))
                return 2;
            o.bkgd = k == 0 ? 1 : k == 1 ? 0 : 2; /* 0 black, 1 white, 2 random */
        } else if (OPT("--port")) {
            ok = nc_cli_port(cmd, v, &o.view_port);
        } else if (OPT("--host"))
            o.view_host = v;
        else if (!strcmp(a, "--view"))
            o.view = 1;
        else if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage_train(stdout);
            return 0;
        } else if (a[0] != '-' && !o.data)
            o.data = a;
        else {
            fprintf(stderr, "nerfcl train: unknown or incomplete option '%s'\n", a);
            usage_train(stderr);
            return 2;
        }
        if (!ok)
            return 2;
#undef OPT
    }
    if (!o.resume && (!o.data || !o.out)) {
        usage_train(stderr);
        return 2;
    }
    for (const char *p = snapshots; p && *p && o.n_snap < 16;) {
        char *e;
        double m = strtod(p, &e);
        if (e == p || !(m > 0)) {
            fprintf(stderr, "nerfcl train: --snapshots takes minutes like 1,2,5 (got '%s')\n", snapshots);
            return 2;
        }
        o.snap_min[o.n_snap++] = m;
        p = *e == ',' ? e + 1 : e;
    }
    o.sets = sets;
    o.n_sets = n_sets;
    o.dist = nc_cli_dist();
    /* --device A,B,... (or all): one rank per device, threads of this process */
    if (o.device && (strchr(o.device, ',') || !strcmp(o.device, "all")))
        return train_devices(&o);
    return train_rank(&o);
}

int nc_cmd_render(int argc, char **argv);
static int render_or_eval(int argc, char **argv, int eval);
int nc_cmd_render(int argc, char **argv) { return render_or_eval(argc, argv, 0); }
int nc_cmd_eval(int argc, char **argv) { return render_or_eval(argc, argv, 1); }

static void usage_render(FILE *f)
{
    fprintf(f, "usage: nerfcl render|eval RUN [--data DIR] [--cameras test|val|train|orbit|spiral] [--frames N]\n"
               "                          [--depth] [--opacity] [--downscale N] [--out DIR] [--limit N] [--device D]\n"
               "                          [--align-steps N] [--camera FILE.json]\n"
               "--camera: one view from {\"c2w\": [3x4 row-major], \"fx\", \"fy\", \"w\", \"h\"} (the viewer's camera).\n"
               "eval of a run that refined its cameras also fits each held-out camera's correction with the\n"
               "scene frozen (N steps of " NC_STR(NC_ALIGN_RAYS) " rays a view, " NC_STR(NC_ALIGN_STEPS) ", the rate decayed tenfold; 0: off) and reports\n"
               "the PSNR with and without that alignment, and cross-fitted: each half of an image (left, right)\n"
               "scored from its camera aligned on the other half, so that no pixel scores a fit it took part in;\n"
               "--align-steps N > 0 does the same for a run that did not (a like-for-like comparison).\n");
}

static int render_or_eval(int argc, char **argv, int eval)
{
    nc_render_opts o;
    nc_render_defaults(&o);
    o.eval = eval;
    const char *cmd = eval ? "nerfcl eval" : "nerfcl render";
    int ok = 1;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
#define OPT(name) (strcmp(a, name) == 0 && v && (i++, 1))
        if (OPT("--data"))
            o.data = v;
        else if (OPT("--split") || OPT("--cameras"))
            o.split = v;
        else if (OPT("--out"))
            o.out = v;
        else if (OPT("--device"))
            o.device = v;
        else if (OPT("--limit"))
            ok = nc_cli_int(cmd, a, v, 0, 1000000, &o.limit);
        else if (OPT("--camera"))
            o.camera = v;
        else if (OPT("--frames"))
            ok = nc_cli_int(cmd, a, v, 1, 100000, &o.frames);
        else if (OPT("--downscale"))
            ok = nc_cli_int(cmd, a, v, 1, 64, &o.downscale);
        else if (OPT("--align-steps"))
            ok = nc_cli_int(cmd, a, v, 0, 100000, &o.align_steps);
        else if (!strcmp(a, "--depth"))
            o.depth = 1;
        else if (!strcmp(a, "--opacity"))
            o.opacity = 1;
        else if (a[0] != '-' && !o.run)
            o.run = a;
        else {
            usage_render(stderr);
            return 2;
        }
        if (!ok)
            return 2;
#undef OPT
    }
    if (!o.run) {
        usage_render(stderr);
        return 2;
    }
    nc_app_out out = nc_cli_out(eval ? "nerfcl eval" : "nerfcl");
    nc_status s = nc_render_run(&o, &out);
    return s == NC_OK ? 0 : nc_cli_fail("nerfcl", s);
}
