/* Times the exported controller FMU (FMI 3) from C: per step, set y, y_ref and the preview, read
 * u, doStep -- what an importer does -- with no interpreter in between.
 *   export_harness BINARY.so RESOURCES_DIR TOKEN STEPS VR_Y VR_YREF VR_PREVIEW VR_U DELTA
 * prints the nanoseconds per step (the median of 7 rounds of STEPS steps). */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi3Functions.h"

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    fprintf(stderr, "[%d] %s\n", (int)status, message);
}

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int compare(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define LOAD(name) fmi3##name##TYPE *name = (fmi3##name##TYPE *)dlsym(lib, "fmi3" #name); if (!name) return 2

int main(int argc, char **argv) {
    if (argc != 10) return 1;
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    LOAD(InstantiateCoSimulation); LOAD(EnterInitializationMode); LOAD(ExitInitializationMode);
    LOAD(SetFloat64); LOAD(GetFloat64); LOAD(DoStep); LOAD(FreeInstance);
    long steps = atol(argv[4]);
    fmi3ValueReference vr_y = atoi(argv[5]), vr_ref = atoi(argv[6]), vr_preview = atoi(argv[7]), vr_u = atoi(argv[8]);
    int delta = atoi(argv[9]);
    double h = 0.0;
    double times[7];
    for (int round = 0; round < 7; round++) {
        fmi3Instance c = InstantiateCoSimulation("bench", argv[3], argv[2], fmi3False, fmi3False, fmi3False, fmi3False,
                                                 NULL, 0, NULL, log_message, NULL);
        if (!c) return 3;
        EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
        ExitInitializationMode(c);
        fmi3ValueReference vr_h = 0;
        (void)vr_h;
        h = atof(getenv("SAMPLE_PERIOD") ? getenv("SAMPLE_PERIOD") : "1.0");
        double preview[64], u = 0.0, sink = 0.0;
        double t0 = now();
        for (long k = 0; k < steps; k++) {
            double y = 3.0 + 0.5 * sin(0.01 * k), ref = 3.3 + sin(0.02 * k);
            for (int i = 0; i < delta; i++) preview[i] = 3.3 + sin(0.02 * (k + 1 + i));
            SetFloat64(c, &vr_y, 1, &y, 1);
            SetFloat64(c, &vr_ref, 1, &ref, 1);
            SetFloat64(c, &vr_preview, 1, preview, delta);
            GetFloat64(c, &vr_u, 1, &u, 1);
            sink += u;
            fmi3Boolean event, terminate, early;
            fmi3Float64 last;
            if (DoStep(c, k * h, h, fmi3True, &event, &terminate, &early, &last) > fmi3Warning) return 4;
        }
        times[round] = (now() - t0) / steps * 1e9;
        if (!isfinite(sink)) fprintf(stderr, "diverged\n");
        FreeInstance(c);
    }
    qsort(times, 7, sizeof times[0], compare);
    printf("%.1f\n", times[3]);
    return 0;
}
