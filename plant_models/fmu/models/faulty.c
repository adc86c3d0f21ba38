/* A test plant that fails on purpose:  y_{k+1} = a y_k + u[0] + u[1].
 *
 * At communication step `fail_step` (never if negative) it fails according to `fail_mode`:
 * 1 doStep returns an error, 2 doStep returns discard, 3 the output becomes NaN,
 * 4 doStep dereferences a null pointer (a segfault, for crash-isolation tests),
 * 5 doStep never returns (a hung FMU, for interruption tests), 6 the output becomes 1e308 (a
 * huge finite number).
 * With `fail_seed` >= 0 only the instance named "..._seed<fail_seed>" fails (esn-fmu names
 * its instances so), to test that one crashing chunk leaves the others alone.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "variables.h"

const size_t N_STATES = 0;
NO_EVENTS

static int chosen(const ModelInstance *m) {
    if (m->r[OFF_fail_seed] < 0) return 1;
    const char *tag = m->name ? strstr(m->name, "_seed") : NULL;
    return tag != NULL && atol(tag + 5) == (long)m->r[OFF_fail_seed];
}

int model_do_step(ModelInstance *m, double t, double h) {
    (void)t; (void)h;
    double *r = m->r;
    if (r[OFF_fail_step] >= 0 && (double)m->steps == r[OFF_fail_step] && chosen(m)) {
        switch ((int)r[OFF_fail_mode]) {
            case 1:
                m->log(m, MODEL_ERROR, "logStatusError", "faulty plant: failing on purpose");
                return MODEL_ERROR;
            case 2:
                m->log(m, MODEL_DISCARD, "logStatusDiscard", "faulty plant: discarding on purpose");
                return MODEL_DISCARD;
            case 3:
                r[OFF_y] = NAN;
                return MODEL_OK;
            case 4:
                *(volatile int *)0 = 1;
                return MODEL_ERROR;
            case 5:
                for (volatile unsigned long spin = 0;; spin++) {
                }
            case 6:
                r[OFF_y] = 1e308;
                return MODEL_OK;
            default:
                break;
        }
    }
    r[OFF_y] = r[OFF_a] * r[OFF_y] + r[OFF_u] + r[OFF_u + 1];
    m->log(m, MODEL_OK, "logEvents", "faulty plant: step done");
    return MODEL_OK;
}

void model_get_states(const ModelInstance *m, double *x) { (void)m; (void)x; }
void model_set_states(ModelInstance *m, const double *x) { (void)m; (void)x; }
void model_derivatives(ModelInstance *m, double *dx) { (void)m; (void)dx; }
void model_outputs(ModelInstance *m) { (void)m; }
