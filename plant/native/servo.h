/* Hobby-servo array model: C twin of plant/servo.py (ServoArray), line by line, checked against it step by step by
 * tests/parity/test_servo_c_vs_servo_py.py. Fixed-size arrays, no allocation per step. The calibration's limits and
 * its pulse -> angle conversion are common/robot.py's (numbers in the generated robot.h), checked against it by
 * tests/parity/test_servo_c_vs_robot_py.py.
 *
 *   servo_apply(s, pulses_us, enabled, now_s, accepted)   a command arrives: validate, queue for the next PWM frame
 *   servo_step(s, dt_s, now_s, measured_rad)              once per physics step: latch due pulses, dead band,
 *                                                         timeout, speed limit -> s->setpoint_rad, s->status
 */
#ifndef REDBOT_SERVO_H
#define REDBOT_SERVO_H

#ifndef SERVO_API
#define SERVO_API
#endif

#include "robot.h"

#define SERVO_MAX ROBOT_N_SERVOS
#define SERVO_QUEUE_MAX 1024
enum { SERVO_ACTIVE = 0, SERVO_LIMP = 1, SERVO_HOLD = 2 };

typedef struct {
    double pwm_hz;        /* PWM frame rate [Hz], [20, 333] */
    double speed_rad_s;   /* no-load speed, > 0 */
    double deadband_us;   /* [0, 50] */
    double delay_s;       /* transport delay, [0, 1] */
    double timeout_s;     /* no valid pulse for this long -> safe state, (0, 60] */
    int safe_state;       /* SERVO_LIMP or SERVO_HOLD */
    int queue_len;        /* pending commands kept, [1, SERVO_QUEUE_MAX] */
} ServoParams;

typedef struct {
    double centre_us, us_per_deg, sign, min_us, max_us;
} ServoCal;

#define SERVO_CAL_DEFAULT ((ServoCal){.centre_us = ROBOT_DEFAULT_CENTRE_US, .us_per_deg = ROBOT_DEFAULT_US_PER_DEG, \
                                      .sign = ROBOT_DEFAULT_SIGN, .min_us = ROBOT_DEFAULT_MIN_US, .max_us = ROBOT_DEFAULT_MAX_US})

typedef struct {
    int n;
    ServoParams p;
    ServoCal cal[SERVO_MAX];
    double q_t[SERVO_QUEUE_MAX];
    double q_pulse[SERVO_QUEUE_MAX][SERVO_MAX];
    unsigned char q_valid[SERVO_QUEUE_MAX][SERVO_MAX];
    int q_head, q_count;
    double setpoint_rad[SERVO_MAX], target_rad[SERVO_MAX], target_us[SERVO_MAX], last_pulse_s[SERVO_MAX];
    int status[SERVO_MAX];
    unsigned char forced_limp[SERVO_MAX];
    long long accepted[SERVO_MAX], rejected[SERVO_MAX], timeouts[SERVO_MAX], queue_dropped;
} ServoArray;

/* Checks parameters and calibrations; on failure writes a reason naming the field into err and returns 0. */
SERVO_API int servo_check(const ServoParams *p, const ServoCal *cal, int n, char *err, int err_sz);
/* common.robot.Calibrations.accepts: the pulse is finite and inside [min_us, max_us]. */
SERVO_API int servo_cal_accepts(const ServoCal *c, double pulse_us);
/* common.robot.Calibrations.angle_rad: (pulse_us - centre_us) / (sign * us_per_deg), in rad. */
SERVO_API double servo_cal_angle_rad(const ServoCal *c, double pulse_us);
/* Sets n, params and calibrations, then servo_reset(measured). Call servo_check first. */
SERVO_API void servo_init(ServoArray *s, const ServoParams *p, const ServoCal *cal, int n, const double *measured_rad);
SERVO_API void servo_reset(ServoArray *s, const double *measured_rad);
SERVO_API double servo_next_frame_s(const ServoArray *s, double t_s);
/* enabled: NULL = all; accepted (may be NULL) gets 1 per servo whose pulse was accepted. Returns the count. */
SERVO_API int servo_apply(ServoArray *s, const double *pulses_us, const unsigned char *enabled, double now_s,
                          unsigned char *accepted);
SERVO_API void servo_step(ServoArray *s, double dt_s, double now_s, const double *measured_rad);
SERVO_API void servo_force_safe(ServoArray *s, int limp);
SERVO_API long long servo_rejected_total(const ServoArray *s);
SERVO_API int servo_sizeof(void);

#endif
