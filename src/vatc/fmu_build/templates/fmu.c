/* vatc FMU: the single translation unit (unity build) listed in modelDescription.xml.
   casadi_functions.c: the CasADi-generated equations; model.c: the model file;
   fmi2Functions.c: the shared FMI 2.0 layer. Build on any platform, e.g.
     cc -O2 -shared -fPIC -fvisibility=hidden -I. fmu.c -o <modelIdentifier>.so -lm
   or with the CMakeLists.txt beside it. */
#include "casadi_functions.c"
#include "model.c"
#include "fmi2Functions.c"
