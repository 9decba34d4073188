/* The MuJoCo plant's physics steps in one call: plant/mujoco_plant.py's MujocoPlant.advance, step for step
 * (servo_step on the measured joint angles -> actuator power and ctrl -> mj_step), on the mjModel and mjData
 * of MuJoCo's Python bindings, with the servo model of servo.c (the C twin of plant/servo.py). */
#include <mujoco/mujoco.h>

#include "servo.h"

#ifndef NATIVE_API
#define NATIVE_API __attribute__((visibility("default")))
#endif

NATIVE_API int native_servo_sizeof(void) { return servo_sizeof(); }

/* Steps steps0 .. steps0 + n - 1 (plant time steps * dt_s). qadr, act, bit: per servo its joint's qpos
 * address, its actuator and its actuator group's disable bit. A LIMP servo's group is disabled (no torque). */
NATIVE_API void native_plant_steps(mjModel *m, mjData *d, ServoArray *s, long long steps0, int n, double dt_s,
                                   const int *qadr, const int *act, const long long *bit) {
    double q[SERVO_MAX];
    for (int j = 0; j < n; j++) {
        for (int i = 0; i < s->n; i++) q[i] = d->qpos[qadr[i]];
        servo_step(s, dt_s, (double)(steps0 + j) * dt_s, q);
        long long disabled = 0;
        for (int i = 0; i < s->n; i++) {
            d->ctrl[act[i]] = s->setpoint_rad[i];
            if (s->status[i] == SERVO_LIMP) disabled += bit[i];
        }
        m->opt.disableactuator = (int)disabled;
        mj_step(m, d);
    }
}

/* The feet touching the floor in d's current contacts: bit 0 the left foot's geom, bit 1 the right's
 * (MujocoPlant.state's rule, without a Python object per contact). */
NATIVE_API int native_foot_contacts(const mjData *d, int floor, int left, int right) {
    int feet = 0;
    for (int c = 0; c < d->ncon; c++) {
        int g1 = d->contact[c].geom[0], g2 = d->contact[c].geom[1];
        int other = g1 == floor ? g2 : g2 == floor ? g1 : -1;
        if (other < 0) continue;
        if (other == left) feet |= 1;
        if (other == right) feet |= 2;
    }
    return feet;
}
