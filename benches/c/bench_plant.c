/* The first plant in plain C (plant_rk4.c) against WaferStageTestbed driven from C, per
 * 1 ms step of the scan, measured in one run:
 *
 *   bench_plant DIR GUID VR_CURRENT STEPS ROUNDS OUT.json
 *
 * DIR is an unzipped WaferStageTestbed.fmu, GUID its guid and VR_CURRENT the value
 * reference of its `current` output (benches/run.sh reads both from modelDescription.xml),
 * STEPS the scan's 1 ms steps. First the testbed is stepped 1 ms at a time (untimed) to
 * record the controller's current; then ROUNDS rounds, the order alternating, each timing
 * (a) the C plant fed that current over the scan: per step set the input, 10 RK4 substeps,
 * the sensor reading; (b) the testbed: one fmi2DoStep over the whole scan (instantiation
 * and initialization untimed). Medians of ns per 1 ms step and of the per-round ratio
 * (b) / (a) go to OUT.json.
 *
 * Built with -DBENCH_CALLGRIND (benches/callgrind.sh) and run under callgrind with
 * --collect-atstart=no, only the timed rounds are counted: the C plant's scan and the
 * testbed's one doStep, none of the recording pass, instantiation or initialization. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "plant_rk4.h"

#ifdef BENCH_CALLGRIND
#include <valgrind/callgrind.h>
#define COLLECT() CALLGRIND_TOGGLE_COLLECT
#else
#define COLLECT()
#endif

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *,
                                     int, int);
typedef int (*SetupExperiment)(fmi2Component, int, double, double, int, double);
typedef int (*Mode)(fmi2Component);
typedef int (*DoStep)(fmi2Component, double, double, int);
typedef int (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef void (*FreeInstance)(fmi2Component);

static void logger(void *env, const char *name, int status, const char *cat, const char *msg, ...) {
    (void)env;
    if (status >= 2) {
        va_list ap;
        va_start(ap, msg);
        fprintf(stderr, "%s [%s] ", name, cat);
        vfprintf(stderr, msg, ap);
        fputc('\n', stderr);
        va_end(ap);
    }
}

static struct {
    Instantiate instantiate;
    SetupExperiment setup;
    Mode enter, exit, terminate;
    DoStep do_step;
    GetReal get_real;
    FreeInstance free_instance;
} api;

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "missing %s\n", name);
        exit(1);
    }
    return f;
}

static void check(int status, const char *what) {
    if (status > 1) { /* fmi2OK or fmi2Warning */
        fprintf(stderr, "%s returned %d\n", what, status);
        exit(1);
    }
}

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n) {
    qsort(v, n, sizeof *v, cmp);
    return v[n / 2];
}

static const char *guid, *resources;
static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static fmi2Component start(double stop) {
    fmi2Component c = api.instantiate("testbed", 1, guid, resources, &callbacks, 0, 0);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        exit(1);
    }
    check(api.setup(c, 0, 0.0, 0.0, 1, stop), "fmi2SetupExperiment");
    check(api.enter(c), "fmi2EnterInitializationMode");
    check(api.exit(c), "fmi2ExitInitializationMode");
    return c;
}

int main(int argc, char **argv) {
    if (argc != 7) {
        fprintf(stderr, "usage: %s DIR GUID VR_CURRENT STEPS ROUNDS OUT.json\n", argv[0]);
        return 2;
    }
    const char *dir = argv[1];
    guid = argv[2];
    fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[3]);
    int steps = atoi(argv[4]), rounds = atoi(argv[5]);
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/WaferStageTestbed.so", dir);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    resources = uri;
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 1;
    }
    api.instantiate = (Instantiate)sym(lib, "fmi2Instantiate");
    api.setup = (SetupExperiment)sym(lib, "fmi2SetupExperiment");
    api.enter = (Mode)sym(lib, "fmi2EnterInitializationMode");
    api.exit = (Mode)sym(lib, "fmi2ExitInitializationMode");
    api.terminate = (Mode)sym(lib, "fmi2Terminate");
    api.do_step = (DoStep)sym(lib, "fmi2DoStep");
    api.get_real = (GetReal)sym(lib, "fmi2GetReal");
    api.free_instance = (FreeInstance)sym(lib, "fmi2FreeInstance");

    const double T = 1e-3, stop = steps * T;
    double *current = malloc(steps * sizeof *current);
    fmi2Component c = start(stop);
    for (int k = 0; k < steps; k++) {
        check(api.get_real(c, &vr, 1, &current[k]), "fmi2GetReal");
        check(api.do_step(c, k * T, T, 1), "fmi2DoStep");
    }
    api.terminate(c);
    api.free_instance(c);

    double *a = malloc(rounds * sizeof *a), *b = malloc(rounds * sizeof *b), *r = malloc(rounds * sizeof *r);
    volatile double sink = 0.0;
    for (int round = 0; round < rounds; round++) {
        double ta = 0.0, tb = 0.0;
        for (int side = 0; side < 2; side++) {
            int plant = (side == 0) == (round % 2 == 0);
            if (plant) {
                PlantRk4 s;
                plant_rk4_init(&s);
                double t0 = now_ns(), y = 0.0;
                COLLECT();
                for (int k = 0; k < steps; k++) {
                    s.current = current[k];
                    plant_rk4_advance_to(&s, (k + 1) * T);
                    y += plant_rk4_measured_position(&s);
                }
                COLLECT();
                ta = now_ns() - t0;
                sink += y;
            } else {
                fmi2Component d = start(stop);
                double t0 = now_ns();
                COLLECT();
                int status = api.do_step(d, 0.0, stop, 1);
                COLLECT();
                tb = now_ns() - t0;
                check(status, "fmi2DoStep (whole scan)");
                api.terminate(d);
                api.free_instance(d);
            }
        }
        a[round] = ta / steps;
        b[round] = tb / steps;
        r[round] = tb / ta;
    }
    double ma = median(a, rounds), mb = median(b, rounds), mr = median(r, rounds);
    printf("plain-C first plant (RK4 0.1 ms): %.0f ns per 1 ms step; WaferStageTestbed one doStep: %.0f ns per "
           "1 ms step; ratio %.3f (median of %d rounds)\n",
           ma, mb, mr, rounds);
    FILE *f = fopen(argv[6], "w");
    if (!f) return 1;
    fprintf(f, "{\"c_plant_ns\": %.3f, \"testbed_ns\": %.3f, \"ratio\": %.5f, \"steps\": %d, \"rounds\": %d}\n", ma, mb,
            mr, steps, rounds);
    fclose(f);
    (void)sink;
    return 0;
}
