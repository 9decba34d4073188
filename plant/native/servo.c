/* Hobby-servo array model: C twin of plant/servo.py (same names, same order of operations), with common/robot.py's
 * calibration limits and conversion; see servo.h. */
#include "servo.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define TIME_EPS_S 1e-9 /* float tolerance on frame boundaries and due times, as in plant/servo.py */

static const double DEG_TO_RAD = 3.14159265358979323846 / 180.0; /* numpy.radians: x * (pi / 180) */

SERVO_API int servo_sizeof(void) { return (int)sizeof(ServoArray); }

SERVO_API int servo_check(const ServoParams *p, const ServoCal *cal, int n, char *err, int err_sz) {
#define FAIL(...) do { snprintf(err, (size_t)err_sz, __VA_ARGS__); return 0; } while (0)
    if (n < 1 || n > SERVO_MAX) FAIL("servo count %d: must be in [1, %d]", n, SERVO_MAX);
    if (!(p->pwm_hz >= ROBOT_PWM_HZ_MIN && p->pwm_hz <= ROBOT_PWM_HZ_MAX))
        FAIL("servo parameter pwm_hz = %g: must be in [%g, %g]", p->pwm_hz, ROBOT_PWM_HZ_MIN, ROBOT_PWM_HZ_MAX);
    if (!(p->speed_rad_s > 0.0 && isfinite(p->speed_rad_s))) FAIL("servo parameter speed_rad_s = %g: must be > 0", p->speed_rad_s);
    if (!(p->deadband_us >= 0.0 && p->deadband_us <= 50.0)) FAIL("servo parameter deadband_us = %g: must be in [0, 50]", p->deadband_us);
    if (!(p->delay_s >= 0.0 && p->delay_s <= 1.0)) FAIL("servo parameter delay_s = %g: must be in [0, 1]", p->delay_s);
    if (!(p->timeout_s > 0.0 && p->timeout_s <= 60.0)) FAIL("servo parameter timeout_s = %g: must be in (0, 60]", p->timeout_s);
    if (p->safe_state != SERVO_LIMP && p->safe_state != SERVO_HOLD) FAIL("servo parameter safe_state = %d: must be 1 (limp) or 2 (hold)", p->safe_state);
    if (p->queue_len < 1 || p->queue_len > SERVO_QUEUE_MAX) FAIL("servo parameter queue_len = %d: must be in [1, %d]", p->queue_len, SERVO_QUEUE_MAX);
    for (int i = 0; i < n; i++) {
        const ServoCal *c = &cal[i];
        if (!(c->centre_us >= ROBOT_PULSE_MIN_US && c->centre_us <= ROBOT_PULSE_MAX_US))
            FAIL("servo %d centre_us = %g: must be in [%g, %g]", i, c->centre_us, ROBOT_PULSE_MIN_US, ROBOT_PULSE_MAX_US);
        if (!(c->us_per_deg > 0.0 && c->us_per_deg <= ROBOT_US_PER_DEG_MAX))
            FAIL("servo %d us_per_deg = %g: must be in (0, %g]", i, c->us_per_deg, ROBOT_US_PER_DEG_MAX);
        if (c->sign != 1.0 && c->sign != -1.0) FAIL("servo %d sign = %g: must be 1 or -1", i, c->sign);
        if (!(c->min_us >= ROBOT_PULSE_MIN_US && c->max_us <= ROBOT_PULSE_MAX_US && c->min_us < c->max_us))
            FAIL("servo %d min_us = %g, max_us = %g: need %g <= min_us < max_us <= %g", i, c->min_us, c->max_us,
                 ROBOT_PULSE_MIN_US, ROBOT_PULSE_MAX_US);
        if (!(c->centre_us >= c->min_us && c->centre_us <= c->max_us))
            FAIL("servo %d centre_us = %g: must lie in [min_us, max_us] = [%g, %g]", i, c->centre_us, c->min_us, c->max_us);
    }
    return 1;
#undef FAIL
}

SERVO_API int servo_cal_accepts(const ServoCal *c, double pulse_us) {
    return isfinite(pulse_us) && pulse_us >= c->min_us && pulse_us <= c->max_us;
}

SERVO_API double servo_cal_angle_rad(const ServoCal *c, double pulse_us) {
    return ((pulse_us - c->centre_us) / (c->sign * c->us_per_deg)) * DEG_TO_RAD;
}

SERVO_API void servo_init(ServoArray *s, const ServoParams *p, const ServoCal *cal, int n, const double *measured_rad) {
    memset(s, 0, sizeof(*s));
    s->n = n;
    s->p = *p;
    memcpy(s->cal, cal, sizeof(ServoCal) * (size_t)n);
    servo_reset(s, measured_rad);
}

SERVO_API void servo_reset(ServoArray *s, const double *measured_rad) {
    for (int i = 0; i < s->n; i++) {
        s->setpoint_rad[i] = measured_rad[i];
        s->target_rad[i] = measured_rad[i];
        s->target_us[i] = NAN;
        s->last_pulse_s[i] = -INFINITY;
        s->status[i] = s->p.safe_state;
        s->forced_limp[i] = 0;
        s->accepted[i] = s->rejected[i] = s->timeouts[i] = 0;
    }
    s->queue_dropped = 0;
    s->q_head = 0;
    s->q_count = 0;
}

SERVO_API double servo_next_frame_s(const ServoArray *s, double t_s) {
    double k = ceil(t_s * s->p.pwm_hz - TIME_EPS_S);
    return k / s->p.pwm_hz;
}

SERVO_API int servo_apply(ServoArray *s, const double *pulses_us, const unsigned char *enabled, double now_s,
                          unsigned char *accepted) {
    unsigned char valid[SERVO_MAX];
    int nvalid = 0;
    for (int i = 0; i < s->n; i++) {
        int send = enabled == NULL || enabled[i];
        double p = pulses_us[i];
        valid[i] = (unsigned char)(send && servo_cal_accepts(&s->cal[i], p));
        if (send && !valid[i]) s->rejected[i]++;
        if (valid[i]) { s->accepted[i]++; nvalid++; }
        if (accepted) accepted[i] = valid[i];
    }
    if (nvalid) {
        int k = s->p.queue_len;
        if (s->q_count == k) { /* full: drop the oldest pending command */
            s->q_head = (s->q_head + 1) % k;
            s->q_count--;
            s->queue_dropped++;
        }
        int slot = (s->q_head + s->q_count) % k;
        s->q_t[slot] = servo_next_frame_s(s, now_s + s->p.delay_s);
        for (int i = 0; i < s->n; i++) {
            s->q_pulse[slot][i] = valid[i] ? pulses_us[i] : 0.0;
            s->q_valid[slot][i] = valid[i];
        }
        s->q_count++;
    }
    return nvalid;
}

/* A queued command reaches the servos at a frame boundary: dead band, then the new target. */
static void latch(ServoArray *s, const double *pulses, const unsigned char *valid, double t_s) {
    for (int i = 0; i < s->n; i++) {
        if (!valid[i]) continue;
        int inside = fabs(pulses[i] - s->target_us[i]) < s->p.deadband_us; /* NaN target -> 0 -> moved */
        if (!inside) {
            s->target_us[i] = pulses[i];
            s->target_rad[i] = servo_cal_angle_rad(&s->cal[i], pulses[i]);
        }
        s->last_pulse_s[i] = t_s;
        s->forced_limp[i] = 0;
    }
}

SERVO_API void servo_step(ServoArray *s, double dt_s, double now_s, const double *measured_rad) {
    int k = s->p.queue_len;
    while (s->q_count && s->q_t[s->q_head] <= now_s + TIME_EPS_S) {
        int h = s->q_head;
        latch(s, s->q_pulse[h], s->q_valid[h], s->q_t[h]);
        s->q_head = (h + 1) % k;
        s->q_count--;
    }
    for (int i = 0; i < s->n; i++) {
        int alive = (now_s - s->last_pulse_s[i]) <= s->p.timeout_s + TIME_EPS_S;
        if (s->status[i] == SERVO_ACTIVE && !alive) s->timeouts[i]++;
        s->status[i] = alive ? SERVO_ACTIVE : s->p.safe_state;
        if (s->forced_limp[i]) s->status[i] = SERVO_LIMP;
    }
    double max_move = s->p.speed_rad_s * dt_s;
    for (int i = 0; i < s->n; i++) {
        double move = s->target_rad[i] - s->setpoint_rad[i];
        if (move > max_move) move = max_move;
        if (move < -max_move) move = -max_move;
        s->setpoint_rad[i] += move;
        /* an unpowered servo's set-point tracks the joint, so on resume it drives from where the joint is */
        if (s->status[i] == SERVO_LIMP) s->setpoint_rad[i] = measured_rad[i];
    }
}

SERVO_API void servo_force_safe(ServoArray *s, int limp) {
    for (int i = 0; i < s->n; i++) {
        s->last_pulse_s[i] = -INFINITY;
        if (limp) s->forced_limp[i] = 1;
    }
    s->q_count = 0;
}

SERVO_API long long servo_rejected_total(const ServoArray *s) {
    long long r = 0;
    for (int i = 0; i < s->n; i++) r += s->rejected[i];
    return r;
}
