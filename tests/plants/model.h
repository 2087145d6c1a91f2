/* The interface between a test plant's equations (stiff_stage.c, stick_slip_stage.c) and
 * the FMI glue (core.c, fmi2_glue.c, fmi3_glue.c).
 *
 * Every variable is a double addressed by its value reference. plant_vars.h is written by
 * tests/python/foreign_plants.py from the plant's table, the same table that writes
 * modelDescription.xml, so the C code and the XML cannot disagree on a value reference. */
#ifndef PLANT_MODEL_H
#define PLANT_MODEL_H

#include <stddef.h>

/* What the glue may do with a variable (VAR_KIND[vr]). */
enum {
    KIND_PARAMETER = 0,  /* fixed: set before initialization ends            */
    KIND_INPUT = 1,      /* set at any time                                   */
    KIND_STATE = 2,      /* continuous state: start value before init, then setContinuousStates */
    KIND_DERIVATIVE = 3, /* calculated                                         */
    KIND_CALCULATED = 4, /* outputs, locals, event indicators, discrete states */
    KIND_TIME = 5,       /* the independent variable: reads the instance's time  */
};

#include "plant_vars.h"


typedef struct {
    double time;
    double v[NV];         /* every variable, by value reference                      */
    double next_event;    /* the next time event [s]; INFINITY when there is none    */
    int terminate;        /* the plant asks the host to end the simulation           */
    char message[256];    /* why (logged by the glue)                                */
} Model;

/* A time event is due at `time` when time >= next_event - TIME_EVENT_EPS. */
#define TIME_EVENT_EPS 1e-12

/* The plant's equations (one file per plant). */

/* NULL when every parameter is valid; otherwise a message naming the variable (in buf). */
const char *model_check(const Model *m, char *buf, size_t n);
/* The initial discrete states at m->time, after the parameters and start values are set. */
void model_start(Model *m);
/* The derivatives, the continuous outputs and the event indicators from the continuous
 * states, the inputs, the discrete states and the time. */
void model_eval(Model *m);
/* The discrete update at an event (time, state or step event, or the initial one); may
 * re-initialize continuous states (returns 1 then) and set m->terminate. */
int model_event(Model *m);
/* After an accepted integrator step: 1 requests an event (a step event). */
int model_step_done(Model *m);

#endif
