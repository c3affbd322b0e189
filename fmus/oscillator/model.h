/*
 * Harmonic oscillator (see model.c): value references, state and cache layout.  Must match modelDescription.xml.
 */
#ifndef OSCILLATOR_MODEL_H
#define OSCILLATOR_MODEL_H

#define MODEL_GUID "{3f0b6c1e-52a4-4d7e-9c61-0a8e5b7d2f94}"

enum { VR_F = 0, VR_X = 1, VR_V = 2, VR_OMEGA = 3, VR_X0 = 4, VR_V0 = 5, VR_CROSSINGS = 6, MODEL_N_VARIABLES };

/* state: position [m], velocity [m/s] */
enum { S_X = 0, S_V = 1, MODEL_N_STATES = 2 };

enum { C_UNUSED = 0, MODEL_N_CACHE };

/* Model Exchange: one event indicator, x (its zero crossings are counted); a macro, read by the preprocessor. */
#define MODEL_N_EVENT_INDICATORS 1

#endif /* OSCILLATOR_MODEL_H */
