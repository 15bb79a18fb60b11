/* A master that leaves FMU states to the FMU: it takes states (get, copy into a given one,
   deserialize) and frees the instance without fmi2FreeFMUstate / fmi3FreeFMUState on some
   of them. FreeInstance frees "all the allocated memory" of the instance (FMI 2.0 and 3.0),
   so under valgrind nothing may be lost (test_harness_valgrind.py).

   unfreed_states 2|3 MODEL.so GUID  ->  exit 0, or 1 with the failed call on stderr */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

#define NEED(call)                                                      \
    if ((call) != 0) {                                                  \
        fprintf(stderr, "%s failed (line %d)\n", #call, __LINE__);      \
        return 1;                                                       \
    }

static void *symbol(void *dll, const char *name) {
    void *f = dlsym(dll, name);
    if (!f) {
        fprintf(stderr, "missing %s\n", name);
        exit(1);
    }
    return f;
}

static void log2(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                 fmi2String m, ...) {
    (void)e, (void)n, (void)s, (void)c, (void)m;
}

static int fmi2(void *dll, const char *guid) {
    fmi2CallbackFunctions cb = {log2, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *instantiate = symbol(dll, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = symbol(dll, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = symbol(dll, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_ = symbol(dll, "fmi2ExitInitializationMode");
    fmi2DoStepTYPE *step = symbol(dll, "fmi2DoStep");
    fmi2GetFMUstateTYPE *get = symbol(dll, "fmi2GetFMUstate");
    fmi2FreeFMUstateTYPE *release = symbol(dll, "fmi2FreeFMUstate");
    fmi2SerializedFMUstateSizeTYPE *size_of = symbol(dll, "fmi2SerializedFMUstateSize");
    fmi2SerializeFMUstateTYPE *serialize = symbol(dll, "fmi2SerializeFMUstate");
    fmi2DeSerializeFMUstateTYPE *deserialize = symbol(dll, "fmi2DeSerializeFMUstate");
    fmi2FreeInstanceTYPE *free_instance = symbol(dll, "fmi2FreeInstance");
    fmi2FMUstate a = NULL, b = NULL, c = NULL, freed = NULL;
    fmi2Byte *blob;
    size_t size;
    fmi2Component S = instantiate("unfreed", fmi2CoSimulation, guid, "", &cb, 0, 0);
    if (!S) return 1;
    NEED(setup(S, 0, 0.0, 0.0, 0, 0.0))
    NEED(enter(S))
    NEED(exit_(S))
    NEED(get(S, &a))
    NEED(get(S, &freed))
    NEED(step(S, 0.0, 1e-3, 1))
    NEED(get(S, &a)) /* into the same state again: no new allocation */
    NEED(size_of(S, a, &size))
    blob = (fmi2Byte *)malloc(size);
    NEED(serialize(S, a, blob, size))
    NEED(deserialize(S, blob, size, &b))
    free(blob);
    NEED(get(S, &c))
    NEED(release(S, &freed)) /* one freed by the importer, in the middle of the list */
    free_instance(S);        /* a, b, c: the FMU's to free */
    return 0;
}

static int fmi3(void *dll, const char *guid) {
    fmi3InstantiateCoSimulationTYPE *instantiate = symbol(dll, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter = symbol(dll, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_ = symbol(dll, "fmi3ExitInitializationMode");
    fmi3DoStepTYPE *step = symbol(dll, "fmi3DoStep");
    fmi3GetFMUStateTYPE *get = symbol(dll, "fmi3GetFMUState");
    fmi3FreeFMUStateTYPE *release = symbol(dll, "fmi3FreeFMUState");
    fmi3SerializedFMUStateSizeTYPE *size_of = symbol(dll, "fmi3SerializedFMUStateSize");
    fmi3SerializeFMUStateTYPE *serialize = symbol(dll, "fmi3SerializeFMUState");
    fmi3DeserializeFMUStateTYPE *deserialize = symbol(dll, "fmi3DeserializeFMUState");
    fmi3FreeInstanceTYPE *free_instance = symbol(dll, "fmi3FreeInstance");
    fmi3FMUState a = NULL, b = NULL, c = NULL, freed = NULL;
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    fmi3Byte *blob;
    size_t size;
    fmi3Instance S = instantiate("unfreed", guid, NULL, fmi3False, fmi3False, fmi3False,
                                 fmi3False, NULL, 0, NULL, NULL, NULL);
    if (!S) return 1;
    NEED(enter(S, fmi3False, 0.0, 0.0, fmi3False, 0.0))
    NEED(exit_(S))
    NEED(get(S, &freed))
    NEED(get(S, &a))
    NEED(step(S, 0.0, 1e-3, fmi3True, &event, &terminate, &early, &last))
    NEED(get(S, &a))
    NEED(size_of(S, a, &size))
    blob = (fmi3Byte *)malloc(size);
    NEED(serialize(S, a, blob, size))
    NEED(deserialize(S, blob, size, &b))
    free(blob);
    NEED(get(S, &c))
    NEED(release(S, &freed)) /* the oldest, at the end of the list */
    free_instance(S);
    return 0;
}

int main(int argc, char **argv) {
    void *dll;
    int status;
    if (argc != 4) return 2;
    dll = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (!dll) {
        fprintf(stderr, "%s\n", dlerror());
        return 1;
    }
    status = argv[1][0] == '3' ? fmi3(dll, argv[3]) : fmi2(dll, argv[3]);
    dlclose(dll);
    return status;
}
