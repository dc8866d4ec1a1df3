/* Cameras as training and evaluation judge them: the controlled test's
 * perturbation, the refined cameras' report (RUN/cameras.json), and the
 * held-out cameras aligned to a run that refined its own. */
#ifndef NC_APP_CAMERAS_H
#define NC_APP_CAMERAS_H
#include "nerfcl/nerf.h"
#include "nerfcl/scene.h"
#include "app.h"
#include "run_config.h"

/* every camera turned by rot_deg about a random axis, its centre moved by
 * trans x its distance in a random direction (Philox of seed, view,
 * PERTURB), the focal scaled by 1 + focal */
void nc_cameras_perturb(nc_scene *s, double rot_deg, double trans, double focal, uint64_t seed);
/* a run that refined its cameras: RUN/cameras.json and the corrections' size
 * (said); with truth (the unperturbed cameras), the errors before and after */
nc_status nc_cameras_report(const char *run, nc_nerf *n, const nc_scene *sc, const float *truth, double lens,
                            const nc_app_out *o);
/* RUN/cameras.json also says where a camera given in the capture's frame
 * goes in the refined one (held_out: the similarity of the given training
 * cameras onto the refined, the refined lens, and lens: the controlled
 * test's focal error, the capture's, which the held-out views share); this
 * moves the first nv cameras of sc there and gives the copy `given` the
 * capture's lens: 1, or 0 (said) without the record */
int nc_cameras_place(const char *run, nc_scene *sc, float *given, int nv, const nc_app_out *o);
/* the first nv cameras of sc, each one's correction fitted with the scene of
 * checkpoint kpath frozen, for `steps` steps of NC_ALIGN_RAYS rays a view,
 * into cams, fitted on the pixels of the window win (x0 y0 w h; NULL: all);
 * eval's default for a run that refined its cameras is NC_ALIGN_STEPS */
#define NC_ALIGN_STEPS 300
#define NC_ALIGN_RAYS 64
nc_status nc_cameras_align(nc_backend *be, const nc_run_config *rc, const char *kpath, nc_scene *sc, int nv,
                           int steps, int placed, const int *win, float *cams);
#endif
