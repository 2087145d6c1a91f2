/* One sample exchange through the FMI C API, repeated: the driver that benches/callgrind.sh
 * runs under callgrind to count the instructions of each call kind.
 *
 *   exchange LIB VERSION TOKEN N VR_IN,VR_IN,... VR_OUT [VR_INT=VALUE]
 *
 * LIB is a co-simulation FMU's shared library, VERSION 2 or 3, TOKEN its GUID
 * (instantiation token). After instantiation and initialization (the integer VR_INT set to
 * VALUE first when given: fmi2SetInteger, fmi3SetInt64), N exchanges of one sample each:
 * one SetReal (fmi3SetFloat64) of the inputs VR_IN, one DoStep of 1 ms, one GetReal
 * (fmi3GetFloat64) of VR_OUT. No other call of those three kinds is made, so the
 * inclusive count of each function divided by N is its cost per call. Every status is
 * checked: anything but OK ends the driver with a message. */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_IN 16

typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} fmi2CallbackFunctions;

static void logger2(void *env, const char *name, int status, const char *cat, const char *msg, ...) {
    (void)env;
    va_list ap;
    va_start(ap, msg);
    fprintf(stderr, "%s [%s] %d: ", name, cat, status);
    vfprintf(stderr, msg, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static void logger3(void *env, int status, const char *cat, const char *msg) {
    (void)env;
    fprintf(stderr, "[%s] %d: %s\n", cat, status, msg);
}

static void *lib;

static void *sym(const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "exchange: %s is not exported by the library\n", name);
        exit(1);
    }
    return f;
}

static void ok(int status, const char *what) {
    if (status != 0) {
        fprintf(stderr, "exchange: %s returned status %d; expected OK (0)\n", what, status);
        exit(1);
    }
}

static size_t parse_refs(char *text, unsigned int *vr) {
    size_t n = 0;
    for (char *tok = strtok(text, ","); tok; tok = strtok(NULL, ",")) {
        if (n == MAX_IN) {
            fprintf(stderr, "exchange: more than %d input value references\n", MAX_IN);
            exit(2);
        }
        vr[n++] = (unsigned int)strtoul(tok, NULL, 10);
    }
    return n;
}

/* Inputs of sample k: slowly varying, small (a tracking error of a few micrometres). */
static void inputs(long k, size_t n, double *u) {
    for (size_t i = 0; i < n; i++) {
        u[i] = (i == 0 ? 3e-6 : 1e-7 * (double)i) * sin(0.0314 * (double)k + (double)i);
    }
}

static int run2(const char *token, long n, const unsigned int *in, size_t nin, unsigned int out, long int_vr,
                long int_value) {
    typedef void *(*Instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *,
                                 int, int);
    typedef int (*Setup)(void *, int, double, double, int, double);
    typedef int (*Mode)(void *);
    typedef int (*SetInteger)(void *, const unsigned int *, size_t, const int *);
    typedef int (*SetReal)(void *, const unsigned int *, size_t, const double *);
    typedef int (*GetReal)(void *, const unsigned int *, size_t, double *);
    typedef int (*DoStep)(void *, double, double, int);
    typedef void (*Free)(void *);
    fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
    void *c = ((Instantiate)sym("fmi2Instantiate"))("exchange", 1, token, NULL, &cb, 0, 0);
    if (!c) {
        fprintf(stderr, "exchange: fmi2Instantiate failed\n");
        return 1;
    }
    ok(((Setup)sym("fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
    if (int_vr >= 0) {
        unsigned int vr = (unsigned int)int_vr;
        int v = (int)int_value;
        ok(((SetInteger)sym("fmi2SetInteger"))(c, &vr, 1, &v), "fmi2SetInteger");
    }
    ok(((Mode)sym("fmi2EnterInitializationMode"))(c), "fmi2EnterInitializationMode");
    ok(((Mode)sym("fmi2ExitInitializationMode"))(c), "fmi2ExitInitializationMode");
    SetReal set = (SetReal)sym("fmi2SetReal");
    GetReal get = (GetReal)sym("fmi2GetReal");
    DoStep step = (DoStep)sym("fmi2DoStep");
    double u[MAX_IN], y = 0.0, sum = 0.0;
    for (long k = 0; k < n; k++) {
        inputs(k, nin, u);
        ok(set(c, in, nin, u), "fmi2SetReal");
        ok(step(c, (double)k * 1e-3, 1e-3, 1), "fmi2DoStep");
        ok(get(c, &out, 1, &y), "fmi2GetReal");
        sum += y;
    }
    printf("%.17g\n", sum);
    ((Free)sym("fmi2FreeInstance"))(c);
    return 0;
}

static int run3(const char *token, long n, const unsigned int *in, size_t nin, unsigned int out, long int_vr,
                long int_value) {
    typedef void *(*Instantiate)(const char *, const char *, const char *, bool, bool, bool, bool,
                                 const unsigned int *, size_t, void *, void (*)(void *, int, const char *, const char *),
                                 void *);
    typedef int (*EnterInit)(void *, bool, double, double, bool, double);
    typedef int (*Mode)(void *);
    typedef int (*SetInt64)(void *, const unsigned int *, size_t, const int64_t *, size_t);
    typedef int (*SetFloat64)(void *, const unsigned int *, size_t, const double *, size_t);
    typedef int (*GetFloat64)(void *, const unsigned int *, size_t, double *, size_t);
    typedef int (*DoStep)(void *, double, double, bool, bool *, bool *, bool *, double *);
    typedef void (*Free)(void *);
    void *c = ((Instantiate)sym("fmi3InstantiateCoSimulation"))("exchange", token, NULL, false, false, false, false,
                                                                 NULL, 0, NULL, logger3, NULL);
    if (!c) {
        fprintf(stderr, "exchange: fmi3InstantiateCoSimulation failed\n");
        return 1;
    }
    if (int_vr >= 0) {
        unsigned int vr = (unsigned int)int_vr;
        int64_t v = int_value;
        ok(((SetInt64)sym("fmi3SetInt64"))(c, &vr, 1, &v, 1), "fmi3SetInt64");
    }
    ok(((EnterInit)sym("fmi3EnterInitializationMode"))(c, false, 0.0, 0.0, false, 0.0),
       "fmi3EnterInitializationMode");
    ok(((Mode)sym("fmi3ExitInitializationMode"))(c), "fmi3ExitInitializationMode");
    SetFloat64 set = (SetFloat64)sym("fmi3SetFloat64");
    GetFloat64 get = (GetFloat64)sym("fmi3GetFloat64");
    DoStep step = (DoStep)sym("fmi3DoStep");
    double u[MAX_IN], y = 0.0, sum = 0.0, last = 0.0;
    bool event, terminate, early;
    for (long k = 0; k < n; k++) {
        inputs(k, nin, u);
        ok(set(c, in, nin, u, nin), "fmi3SetFloat64");
        ok(step(c, (double)k * 1e-3, 1e-3, true, &event, &terminate, &early, &last), "fmi3DoStep");
        ok(get(c, &out, 1, &y, 1), "fmi3GetFloat64");
        sum += y;
    }
    printf("%.17g\n", sum);
    ((Free)sym("fmi3FreeInstance"))(c);
    return 0;
}

int main(int argc, char **argv) {
    if (argc != 7 && argc != 8) {
        fprintf(stderr, "usage: exchange LIB VERSION TOKEN N VR_IN,VR_IN,... VR_OUT [VR_INT=VALUE]\n");
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "exchange: cannot load %s: %s\n", argv[1], dlerror());
        return 1;
    }
    long n = strtol(argv[4], NULL, 10);
    unsigned int in[MAX_IN];
    size_t nin = parse_refs(argv[5], in);
    unsigned int out = (unsigned int)strtoul(argv[6], NULL, 10);
    long int_vr = -1, int_value = 0;
    if (argc == 8 && sscanf(argv[7], "%ld=%ld", &int_vr, &int_value) != 2) {
        fprintf(stderr, "exchange: expected VR_INT=VALUE, got %s\n", argv[7]);
        return 2;
    }
    if (strcmp(argv[2], "2") == 0) return run2(argv[3], n, in, nin, out, int_vr, int_value);
    if (strcmp(argv[2], "3") == 0) return run3(argv[3], n, in, nin, out, int_vr, int_value);
    fprintf(stderr, "exchange: VERSION = %s; expected 2 or 3\n", argv[2]);
    return 2;
}
