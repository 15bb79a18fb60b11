/* vatc FMU: the single translation unit (unity build) listed in modelDescription.xml.
   casadi_functions.c: the CasADi-generated equations; model.c: the model file;
   fmi2Functions.c or fmi3Functions.c: the FMI 2.0 or 3.0 layer (config.h says which; both
   on fmuCommon.c). Build on any platform, e.g.
     cc -O2 -shared -fPIC -I. fmu.c -o <modelIdentifier>.so -lm
   or with the CMakeLists.txt beside it, or `fmpy compile`. Only the fmi2 functions are
   exported: every other function is static, or (the CasADi helpers) carries the per-FMU
   prefix of config.h and hidden visibility. With -DFMI2_FUNCTION_PREFIX=<prefix>_ (FMI 3.0:
   -DFMI3_FUNCTION_PREFIX=<prefix>_) the FMI functions are <prefix>_fmi2DoStep etc., so that
   several FMUs link into one program. */
#include "config.h"

#include <math.h>

/* glibc >= 2.29 has new versions of exp, log, pow (and exp2, log2); binding the original
   versions lets the binary load on glibc 2.17 (the results differ by < 1 ulp at most). */
#if defined(__GLIBC__) && !defined(VATC_NO_SYMVER) && !defined(__clang_analyzer__)
#if defined(__x86_64__)
#define VATC_GLIBC_BASE "GLIBC_2.2.5"
#elif defined(__aarch64__)
#define VATC_GLIBC_BASE "GLIBC_2.17"
#endif
#ifdef VATC_GLIBC_BASE
__asm__(".symver exp,exp@" VATC_GLIBC_BASE);
__asm__(".symver log,log@" VATC_GLIBC_BASE);
__asm__(".symver pow,pow@" VATC_GLIBC_BASE);
#endif
#endif

/* the CasADi functions: static (CASADI_SYMBOL_EXPORT), their helpers prefixed and hidden */
#define CASADI_SYMBOL_EXPORT static
#if defined(__GNUC__)
#pragma GCC visibility push(hidden)
#endif
#include "casadi_functions.c"
#if defined(__GNUC__)
#pragma GCC visibility pop
#endif

#include "model.c"
#if VATC_FMI_VERSION == 3
#include "fmi3Functions.c"
#else
#include "fmi2Functions.c"
#endif
