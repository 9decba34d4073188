/* Value references of RedBotPlant.fmu: the ONE table both the C code and fmu/plant/build.py (which parses the
 * #defines below) use. Per-servo variables are BASE + servo slot, slots in the order of ROBOT_SERVO_NAMES
 * (common/robot.py SERVOS, in robot.h, which fmu/plant/build.py generates). */
#ifndef REDBOT_VR_H
#define REDBOT_VR_H

#include "robot.h"

#define N_SERVO_VARS ROBOT_N_SERVOS
#if N_SERVO_VARS > 10
#error "per-servo value references are 10 apart: at most 10 servo slots"
#endif

#define VR_TIME 0                 /* FMI 3 independent variable (s) */

/* inputs */
#define VR_PULSE_US 10            /* + servo: commanded pulse width (us) */
#define VR_ENABLED 20             /* + servo: Boolean, servo gets the pulse of this command */
#define VR_COMMAND_SEQ 30         /* Integer: command_mode 1: a new command when this changes */
#define VR_FORCE_SAFE 31          /* Integer: 0 none, 1 safe state, 2 limp (ESTOP); acts at the next doStep */

/* outputs */
#define VR_ANGLE_RAD 100          /* + servo: joint angle (rad) */
#define VR_VELOCITY_RAD_S 110     /* + servo: joint velocity (rad/s) */
#define VR_STATUS 120             /* + servo: Integer, 0 active, 1 limp, 2 hold */
#define VR_CONTACT_LEFT 130       /* Boolean */
#define VR_CONTACT_RIGHT 131      /* Boolean */
#define VR_TORSO_HEIGHT_M 140
#define VR_TORSO_PITCH_RAD 141
#define VR_X_M 142
#define VR_PULSES_REJECTED 143    /* Integer */
#define VR_INPUTS_REJECTED 144    /* Integer: values refused by a setter (not finite, out of range) */
#define VR_SERVOS_TIMED_OUT 145   /* Integer: servos in their safe state after a timeout (no new pulse for timeout_s) */

/* parameters (fixed: set before the end of initialization; tunable: also between steps) */
#define VR_PHYSICS_DT_S 200
#define VR_ROOT 201               /* Integer: 0 boom, 1 planar */
#define VR_ANKLES_DRIVEN 202      /* Boolean */
#define VR_PWM_HZ 203
#define VR_SPEED_RAD_S 204
#define VR_DEADBAND_US 205
#define VR_DELAY_S 206
#define VR_TIMEOUT_S 207          /* 0: off */
#define VR_SAFE_STATE 208         /* Integer: 1 limp, 2 hold */
#define VR_QUEUE_LEN 209          /* Integer */
#define VR_COMMAND_MODE 210       /* Integer: 0 held (a changed input is a new pulse), 1 counted (on command_seq) */
#define VR_MAX_STEP_S 211         /* longest communication step accepted */

#define VR_CENTRE_US 300          /* + servo */
#define VR_US_PER_DEG 310         /* + servo */
#define VR_REVERSED 320           /* + servo, Boolean: sign -1 (the pulse falls as the angle rises) */
#define VR_MIN_US 330             /* + servo */
#define VR_MAX_US 340             /* + servo */

#endif
