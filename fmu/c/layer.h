/* What the FMI 3.0 shell (fmi3Functions.c) needs of the FMI 2.0 layer (fmi2Functions.c)
 * besides its API: the layer is the one implementation of the state machine, the argument
 * checks, the logging, the integrator and the FMU state, and the shell maps FMI 3.0 onto
 * it. Not exported (the library is built with -fvisibility=hidden). */
#ifndef LAYER_H
#define LAYER_H

#include "fmi2Functions.h"

/* The componentEnvironment the instance was made with; NULL if `c` is not a live
 * instance of this library. */
void *layerEnvironment(fmi2Component c);

/* Logs `fn: message` as an error of a live instance, which enters the error state;
 * returns fmi2Error (also for a pointer that is not a live instance). */
fmi2Status layerFail(fmi2Component c, const char *fn, const char *message);

/* fmi2OK if `c` is a live instance (nothing is checked of its state). */
fmi2Status layerLive(fmi2Component c);

/* The instance's time. */
double layerTime(fmi2Component c);

/* The library's lock (of its registry), for a model's own process-wide state; not to be
 * held across a call of the layer's API. */
void layerLock(void);
void layerUnlock(void);

#endif
