/* The floor of a model-exchange FMU's cost per communication step: its own functions, called from C.
 *
 *   me_floor LIBRARY GUID NX NZ RHS_PER_STEP ROOTS_PER_STEP STEPS H
 *
 * Loads an FMI 2 model-exchange binary, instantiates and initialises it, then for each of STEPS
 * communication steps of H calls what CVode's callbacks call, as often as CVode called them per step
 * in esn-fmu (benchmarks/bench_fmu.py counts them): RHS_PER_STEP times fmi2SetTime +
 * fmi2SetContinuousStates + fmi2GetDerivatives and ROOTS_PER_STEP times fmi2SetTime +
 * fmi2SetContinuousStates + fmi2GetEventIndicators (fractional rates are spread over the steps).
 * Prints the microseconds per step: no solver, no event handling, no Python, only the FMU's arithmetic
 * and its call overhead.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
}

static void *need(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "me_floor: %s not exported\n", name);
        exit(2);
    }
    return f;
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv) {
    if (argc != 9) {
        fprintf(stderr, "usage: me_floor LIBRARY GUID NX NZ RHS_PER_STEP ROOTS_PER_STEP STEPS H\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "me_floor: %s\n", dlerror());
        return 2;
    }
    size_t nx = (size_t)atol(argv[3]), nz = (size_t)atol(argv[4]);
    double rhs_rate = atof(argv[5]), root_rate = atof(argv[6]), h = atof(argv[8]);
    long steps = atol(argv[7]);

#define LOAD(type, var, name) type *var = (type *)need(lib, name)
    LOAD(fmi2InstantiateTYPE, instantiate, "fmi2Instantiate");
    LOAD(fmi2SetupExperimentTYPE, setup, "fmi2SetupExperiment");
    LOAD(fmi2EnterInitializationModeTYPE, enter_init, "fmi2EnterInitializationMode");
    LOAD(fmi2ExitInitializationModeTYPE, exit_init, "fmi2ExitInitializationMode");
    LOAD(fmi2NewDiscreteStatesTYPE, new_discrete, "fmi2NewDiscreteStates");
    LOAD(fmi2EnterContinuousTimeModeTYPE, enter_ct, "fmi2EnterContinuousTimeMode");
    LOAD(fmi2SetTimeTYPE, set_time, "fmi2SetTime");
    LOAD(fmi2SetContinuousStatesTYPE, set_x, "fmi2SetContinuousStates");
    LOAD(fmi2GetContinuousStatesTYPE, get_x, "fmi2GetContinuousStates");
    LOAD(fmi2GetDerivativesTYPE, get_dx, "fmi2GetDerivatives");
    LOAD(fmi2GetEventIndicatorsTYPE, get_z, "fmi2GetEventIndicators");
    LOAD(fmi2FreeInstanceTYPE, free_instance, "fmi2FreeInstance");
#undef LOAD

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("floor", fmi2ModelExchange, argv[2], "", &callbacks, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "me_floor: fmi2Instantiate failed\n");
        return 1;
    }
    fmi2EventInfo info;
    setup(c, fmi2True, 1e-8, 0.0, fmi2False, 0.0);
    enter_init(c);
    exit_init(c);
    do {
        new_discrete(c, &info);
    } while (info.newDiscreteStatesNeeded);
    enter_ct(c);

    double *x = calloc(nx ? nx : 1, sizeof(double)), *dx = calloc(nx ? nx : 1, sizeof(double));
    double *z = calloc(nz ? nz : 1, sizeof(double)), sink = 0.0;
    get_x(c, x, nx);
    long rhs_done = 0, roots_done = 0;
    double started = now();
    for (long k = 0; k < steps; k++) {
        long rhs_until = lround(rhs_rate * (k + 1)), roots_until = lround(root_rate * (k + 1));
        long n_rhs = rhs_until - rhs_done, n_roots = roots_until - roots_done;
        for (long j = 0; j < n_rhs; j++) {
            set_time(c, h * (k + (j + 1.0) / (n_rhs + 1.0)));
            set_x(c, x, nx);
            get_dx(c, dx, nx);
            sink += dx[0];
        }
        for (long j = 0; j < n_roots; j++) {
            set_time(c, h * (k + (j + 1.0) / (n_roots + 1.0)));
            set_x(c, x, nx);
            get_z(c, z, nz);
            sink += nz ? z[0] : 0.0;
        }
        rhs_done = rhs_until;
        roots_done = roots_until;
    }
    double elapsed = now() - started;
    free_instance(c);
    printf("%.4f %ld %ld %g\n", elapsed / steps * 1e6, rhs_done, roots_done, sink);
    return 0;
}
