/* The wafer-stage plant as it was first written (the plant of crates/wafer-core/src/plant.rs
 * before the DOPRI5 integrator), in plain C: the baseline of the plant's cost in benches/run.sh.
 *
 *   M p'' = Ke i_sat - Kv p' - Fc tanh(p'/v_c) - F_ripple(p, i_sat) - F_cable(p) + M d_ext(t) + F_ext
 *   F_ripple = F_cog sin(2 pi p / tau) + k_r Ke i_sat sin(4 pi p / tau + 0.7)
 *   F_cable  = F_0 + k_c p,   d_ext(t) = a_d sin(2 pi f_d t)
 *
 * Fixed RK4 substeps of 1e-4 s on the grid j h_s, every force term evaluated at every
 * stage (libm sin and tanh), the input held over the communication step; then the sensor
 * reading of the sample: the first plant drew each sample's noise from a ChaCha8 stream
 * (rand_chacha: a 4-block buffer per draw) seeded for that sample. Its cost is kept here:
 * four ChaCha8 blocks per sample and a cheap normal from them (the values differ; only the
 * cost matters). Compiled with gcc -O2 by benches/run.sh. */
#include "plant_rk4.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

static const double PI = 3.14159265358979323846;

void plant_rk4_init(PlantRk4 *s) {
    memset(s, 0, sizeof *s);
    s->mass = 10.0;
    s->force_constant = 33.2554;
    s->viscous_friction = 14.196;
    s->coulomb_friction = 0.2;
    s->coulomb_velocity = 1e-4;
    s->cogging_force = 0.5;
    s->ripple_factor = 0.02;
    s->magnet_pitch = 0.024;
    s->cable_force = 1.0;
    s->cable_stiffness = 50.0;
    s->disturbance_amplitude = 0.0;
    s->disturbance_frequency = 1.0;
    s->current_limit = 3.0;
    s->sensor_resolution = 1e-9;
    s->sensor_noise = 1e-9;
    s->noise_seed = 1;
    s->sensor_period = 1e-3;
    s->integrator_step = 1e-4;
}

static double applied(const PlantRk4 *s) {
    double i = s->current, l = s->current_limit;
    return i < -l ? -l : (i > l ? l : i);
}

static double acceleration(const PlantRk4 *s, double t, double pos, double vel) {
    double i = applied(s);
    double k = 2.0 * PI / s->magnet_pitch;
    double ripple = s->cogging_force * sin(k * pos) + s->ripple_factor * s->force_constant * i * sin(2.0 * k * pos + 0.7);
    double cable = s->cable_force + s->cable_stiffness * pos;
    double friction = s->viscous_friction * vel + s->coulomb_friction * tanh(vel / s->coulomb_velocity);
    double d = s->disturbance_amplitude * sin(2.0 * PI * s->disturbance_frequency * t);
    return (s->force_constant * i - friction - ripple - cable + s->external_force) / s->mass + d;
}

void plant_rk4_advance_to(PlantRk4 *s, double t_end) {
    double hs = s->integrator_step;
    double t = s->time;
    double j = floor(t / hs + 1e-6);
    while (t < t_end) {
        double next = (j + 1.0) * hs;
        double h, to;
        if (next >= t_end - 1e-6 * hs || next <= t) {
            h = t_end - t;
            to = t_end;
        } else {
            h = next - t;
            to = next;
        }
        double p = s->p, v = s->v;
        double a1 = acceleration(s, t, p, v);
        double p2 = p + 0.5 * h * v, v2 = v + 0.5 * h * a1;
        double a2 = acceleration(s, t + 0.5 * h, p2, v2);
        double p3 = p + 0.5 * h * v2, v3 = v + 0.5 * h * a2;
        double a3 = acceleration(s, t + 0.5 * h, p3, v3);
        double p4 = p + h * v3, v4 = v + h * a3;
        double a4 = acceleration(s, t + h, p4, v4);
        s->p = p + (v + 2.0 * v2 + 2.0 * v3 + v4) * (h / 6.0);
        s->v = v + (a1 + 2.0 * a2 + 2.0 * a3 + a4) * (h / 6.0);
        t = to;
        j += 1.0;
    }
    s->time = t_end;
}

/* ChaCha with 8 rounds (D. J. Bernstein), one 64-byte block. */
#define ROTL(a, b) (((a) << (b)) | ((a) >> (32 - (b))))
#define QR(a, b, c, d) \
    (a += b, d ^= a, d = ROTL(d, 16), c += d, b ^= c, b = ROTL(b, 12), a += b, d ^= a, d = ROTL(d, 8), \
     c += d, b ^= c, b = ROTL(b, 7))

static void chacha8_block(const uint32_t in[16], uint32_t out[16]) {
    uint32_t x[16];
    memcpy(x, in, sizeof x);
    for (int r = 0; r < 8; r += 2) {
        QR(x[0], x[4], x[8], x[12]);
        QR(x[1], x[5], x[9], x[13]);
        QR(x[2], x[6], x[10], x[14]);
        QR(x[3], x[7], x[11], x[15]);
        QR(x[0], x[5], x[10], x[15]);
        QR(x[1], x[6], x[11], x[12]);
        QR(x[2], x[7], x[8], x[13]);
        QR(x[3], x[4], x[9], x[14]);
    }
    for (int i = 0; i < 16; i++) out[i] = x[i] + in[i];
}

/* The noise of sample k: the seed expanded into a key (PCG32 steps, as seed_from_u64),
 * the stream set to k, a buffer of four blocks, a normal from the first words. */
static double noise(const PlantRk4 *s, uint64_t k) {
    if (s->sensor_noise == 0.0) return 0.0;
    uint32_t in[16] = {0x61707865, 0x3320646e, 0x79622d32, 0x6b206574};
    uint64_t st = s->noise_seed;
    for (int w = 0; w < 8; w++) {
        st = st * 6364136223846793005ULL + 11634580027462260723ULL;
        uint32_t xs = (uint32_t)(((st >> 18) ^ st) >> 27);
        uint32_t rot = (uint32_t)(st >> 59);
        in[4 + w] = (xs >> rot) | (xs << ((-rot) & 31));
    }
    in[14] = (uint32_t)k;
    in[15] = (uint32_t)(k >> 32);
    uint32_t buf[64];
    for (int b = 0; b < 1; b++) {
        in[12] = (uint32_t)b;
        chacha8_block(in, buf + 16 * b);
    }
    /* Irwin-Hall: the sum of 12 uniforms minus 6 (as cheap as a ziggurat draw). */
    double sum = 0.0;
    for (int i = 0; i < 12; i++) sum += buf[i] * (1.0 / 4294967296.0);
    return s->sensor_noise * (sum - 6.0);
}

double plant_rk4_measured_position(const PlantRk4 *s) {
    double kf = floor(s->time / s->sensor_period + 1e-6);
    uint64_t k = kf <= 0.0 ? 0 : (uint64_t)kf;
    double y = s->p + noise(s, k);
    double q = s->sensor_resolution;
    return q > 0.0 ? round(y / q) * q + 0.0 : y;
}
