/* The first wafer-stage plant in plain C (see plant_rk4.c). */
#ifndef PLANT_RK4_H
#define PLANT_RK4_H
#include <stdint.h>

typedef struct {
    double mass, force_constant, viscous_friction, coulomb_friction, coulomb_velocity;
    double cogging_force, ripple_factor, magnet_pitch, cable_force, cable_stiffness;
    double disturbance_amplitude, disturbance_frequency, current_limit;
    double sensor_resolution, sensor_noise, sensor_period, integrator_step;
    uint64_t noise_seed;
    double p, v, time, current, external_force;
} PlantRk4;

/* The defaults of WaferStagePlant, at rest at 0 at t = 0. */
void plant_rk4_init(PlantRk4 *s);
/* RK4 substeps from s->time to t_end with the input held. */
void plant_rk4_advance_to(PlantRk4 *s, double t_end);
/* The sensor reading at s->time. */
double plant_rk4_measured_position(const PlantRk4 *s);
#endif
