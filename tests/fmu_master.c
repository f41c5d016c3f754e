/* A minimal FMI co-simulation master for the tests (tests/test_fmu_win64.py).
 *
 * Loads an FMU binary with LoadLibrary/GetProcAddress (Windows; dlopen/dlsym elsewhere),
 * instantiates it with the given GUID (instantiation token), runs one step of H seconds
 * per line of the input file with `ref_rad` (value reference given) set to that line's
 * value, and prints the `angle_rad` output before each step. Values travel as the 16 hex
 * digits of their IEEE-754 bits, so no C library's decimal conversion rounds them.
 *
 * Build: cc -std=c99 -DTL_FMI=2|3 -I<FMI headers> fmu_master.c [-ldl]
 * Usage: master LIBRARY GUID REF_VR ANGLE_VR H INPUT_FILE
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if TL_FMI == 3
#include "fmi3FunctionTypes.h"
#else
#include "fmi2FunctionTypes.h"
#endif

#ifdef _WIN32
#include <windows.h>
typedef HMODULE lib_t;
static lib_t lib_open(const char *path) { return LoadLibraryA(path); }
static void *lib_sym(lib_t lib, const char *name) { return (void *)GetProcAddress(lib, name); }
#else
#include <dlfcn.h>
typedef void *lib_t;
static lib_t lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(lib_t lib, const char *name) { return dlsym(lib, name); }
#endif

static lib_t lib;

static void *need(const char *name)
{
    void *f = lib_sym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "master: %s not exported\n", name);
        exit(3);
    }
    return f;
}

static double from_hex(const char *text)
{
    unsigned int hi = 0, lo = 0;
    uint64_t bits;
    double x;
    if (sscanf(text, "%8x%8x", &hi, &lo) != 2) {
        fprintf(stderr, "master: bad input line %s\n", text);
        exit(4);
    }
    bits = ((uint64_t)hi << 32) | (uint64_t)lo;
    memcpy(&x, &bits, sizeof(x));
    return x;
}

static void print_hex(double x)
{
    uint64_t bits;
    memcpy(&bits, &x, sizeof(bits));
    printf("%08x%08x\n", (unsigned int)(bits >> 32), (unsigned int)(bits & 0xffffffffu));
}

#if TL_FMI == 3
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message)
{
    (void)env;
    fprintf(stderr, "fmu [%d] %s: %s\n", (int)status, category, message);
}
#else
#include <stdarg.h>
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    va_start(args, message);
    fprintf(stderr, "fmu %s [%d] %s: ", name, (int)status, category);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}
#endif

#define CHECK(call)                                                     \
    do {                                                                \
        if ((call) != 0) {                                              \
            fprintf(stderr, "master: %s failed at step %ld\n", #call, k); \
            return 5;                                                   \
        }                                                               \
    } while (0)

int main(int argc, char **argv)
{
    char line[64];
    unsigned int ref_vr, angle_vr;
    double h, t = 0.0;
    long k = -1;
    FILE *in;
    if (argc != 7) {
        fprintf(stderr, "usage: master LIBRARY GUID REF_VR ANGLE_VR H INPUT_FILE\n");
        return 2;
    }
    lib = lib_open(argv[1]);
    if (lib == NULL) {
        fprintf(stderr, "master: cannot load %s\n", argv[1]);
        return 3;
    }
    ref_vr = (unsigned int)strtoul(argv[3], NULL, 10);
    angle_vr = (unsigned int)strtoul(argv[4], NULL, 10);
    h = from_hex(argv[5]);
    in = fopen(argv[6], "r");
    if (in == NULL) {
        fprintf(stderr, "master: cannot read %s\n", argv[6]);
        return 2;
    }
    {
#if TL_FMI == 3
        fmi3InstantiateCoSimulationTYPE *inst = (fmi3InstantiateCoSimulationTYPE *)need(
            "fmi3InstantiateCoSimulation");
        fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)need(
            "fmi3EnterInitializationMode");
        fmi3ExitInitializationModeTYPE *leave = (fmi3ExitInitializationModeTYPE *)need(
            "fmi3ExitInitializationMode");
        fmi3GetFloat64TYPE *get = (fmi3GetFloat64TYPE *)need("fmi3GetFloat64");
        fmi3SetFloat64TYPE *set = (fmi3SetFloat64TYPE *)need("fmi3SetFloat64");
        fmi3DoStepTYPE *step = (fmi3DoStepTYPE *)need("fmi3DoStep");
        fmi3TerminateTYPE *term = (fmi3TerminateTYPE *)need("fmi3Terminate");
        fmi3FreeInstanceTYPE *release = (fmi3FreeInstanceTYPE *)need("fmi3FreeInstance");
        fmi3Boolean ev, stop, early;
        fmi3Float64 last;
        fmi3Instance c = inst("master", argv[2], "", fmi3False, fmi3True, fmi3False, fmi3False,
                              NULL, 0, NULL, logger, NULL);
        if (c == NULL) { fprintf(stderr, "master: instantiation failed\n"); return 5; }
        CHECK(enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
        CHECK(leave(c));
        for (k = 0; fgets(line, sizeof(line), in) != NULL; ++k) {
            double ref = from_hex(line), angle = 0.0;
            CHECK(get(c, &angle_vr, 1, &angle, 1));
            print_hex(angle);
            CHECK(set(c, &ref_vr, 1, &ref, 1));
            CHECK(step(c, t, h, fmi3True, &ev, &stop, &early, &last));
            t += h;
        }
        CHECK(term(c));
        release(c);
#else
        fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)need("fmi2Instantiate");
        fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)need("fmi2SetupExperiment");
        fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)need(
            "fmi2EnterInitializationMode");
        fmi2ExitInitializationModeTYPE *leave = (fmi2ExitInitializationModeTYPE *)need(
            "fmi2ExitInitializationMode");
        fmi2GetRealTYPE *get = (fmi2GetRealTYPE *)need("fmi2GetReal");
        fmi2SetRealTYPE *set = (fmi2SetRealTYPE *)need("fmi2SetReal");
        fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)need("fmi2DoStep");
        fmi2TerminateTYPE *term = (fmi2TerminateTYPE *)need("fmi2Terminate");
        fmi2FreeInstanceTYPE *release = (fmi2FreeInstanceTYPE *)need("fmi2FreeInstance");
        fmi2CallbackFunctions cb;
        fmi2Component c;
        cb.logger = logger;
        cb.allocateMemory = calloc;
        cb.freeMemory = free;
        cb.stepFinished = NULL;
        cb.componentEnvironment = NULL;
        c = inst("master", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2True);
        if (c == NULL) { fprintf(stderr, "master: instantiation failed\n"); return 5; }
        CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(enter(c));
        CHECK(leave(c));
        for (k = 0; fgets(line, sizeof(line), in) != NULL; ++k) {
            double ref = from_hex(line), angle = 0.0;
            CHECK(get(c, &angle_vr, 1, &angle));
            print_hex(angle);
            CHECK(set(c, &ref_vr, 1, &ref));
            CHECK(step(c, t, h, fmi2True));
            t += h;
        }
        CHECK(term(c));
        release(c);
#endif
    }
    fclose(in);
    return 0;
}
