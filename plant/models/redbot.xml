<!--
  RedBot: a small planar hobby-servo biped (the ONE source of truth for the model data).

  Frame: x forward, y left, z up; the robot moves in the x-z plane.
  Joint conventions (same as the controller's, all in rad):
    hip   + = flexion, thigh swings forward;      0 = thigh vertical under an upright torso
    knee  + = flexion, shank folds backward;      0 = straight leg
    ankle + = dorsiflexion, toes up;              0 = sole perpendicular to the shank
    root_pitch + = torso leans forward.
  Root joints: root_x (slide), root_z (slide), root_pitch (hinge). Both variants come from this file
  (plant/model.py edits it with MjSpec; the C FMU does the same with mjs_findElement + mjs_delete):
    root "planar": all three root joints kept (free planar motion).
    root "boom":   root_pitch deleted and the torso mounted at the fixed pitch boom_pitch_rad (custom numeric
                   below; torso quat = (cos p/2, 0, sin p/2, 0)), so the pitch is held (a robot on a boom).
    ankles locked (default, five-link): joints and actuators left_ankle/right_ankle deleted (foot welded).
    ankles driven (seven-link): ankle joints and actuators kept.
  Dimensions, masses and servo parameters, with their sources: docs/plant.md.
-->
<mujoco model="redbot">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <!-- Robot geoms collide only with the floor (contype 2 / conaffinity 1; floor 1 / 2). -->
    <geom contype="2" conaffinity="1" condim="3" friction="1.0 0.005 0.0001" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <!-- Servo-driven joint: gear-train friction and damping, reflected rotor inertia. -->
    <joint type="hinge" armature="0.002" damping="0.01" frictionloss="0.02"/>
    <!-- Hobby servo internal position loop: ~1.5 N m stall reached at ~6 deg error (kp), back-EMF
         damping kv = stall torque / no-load speed = 1.5 / 6.2 rad/s. -->
    <position kp="15" kv="0.24" forcerange="-1.5 1.5"/>
  </default>

  <custom>
    <!-- Torso pitch [rad] at which the boom holds it: 15 deg forward, like the human pelvis's anterior tilt, so
         the human hip range (-5..+35 deg flexion, relative to the pelvis) swings the legs about -20..+20 deg
         from vertical. -->
    <numeric name="boom_pitch_rad" data="0.2618"/>
  </custom>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.25 0.3 0.35" rgb2="0.3 0.35 0.4"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>

  <worldbody>
    <light pos="0 -1 2" dir="0 1 -2"/>
    <geom name="floor" type="plane" size="20 1 0.05" material="grid" contype="1" conaffinity="2"/>

    <!-- Torso origin = hip axis; standing hip height 0.197 m (thigh 0.085 + shank 0.085 + sole 0.027), +2 mm. -->
    <body name="torso" pos="0 0 0.199">
      <joint name="root_x" type="slide" axis="1 0 0" armature="0" damping="0" frictionloss="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" armature="0" damping="0" frictionloss="0"/>
      <joint name="root_pitch" type="hinge" axis="0 1 0" armature="0" damping="0" frictionloss="0"/>
      <!-- Frame, battery, controller board and the two hip servos: 0.60 kg. -->
      <geom name="torso" type="box" pos="0 0 0.06" size="0.035 0.07 0.06" mass="0.60" rgba="0.8 0.1 0.1 1"/>
      <site name="hip" pos="0 0 0"/>

      <body name="left_thigh" pos="0 0.045 0">
        <joint name="left_hip" axis="0 -1 0" range="-1.3963 1.3963"/>
        <!-- Bracket and knee servo: 0.15 kg. -->
        <geom name="left_thigh" type="capsule" fromto="0 0 0 0 0 -0.085" size="0.016" mass="0.15" rgba="0.9 0.9 0.9 1"/>
        <body name="left_shank" pos="0 0 -0.085">
          <joint name="left_knee" axis="0 1 0" range="-0.1745 1.3963"/>
          <!-- Bracket (and the ankle servo of the seven-link build): 0.10 kg. -->
          <geom name="left_shank" type="capsule" fromto="0 0 0 0 0 -0.085" size="0.013" mass="0.10" rgba="0.9 0.9 0.9 1"/>
          <body name="left_foot" pos="0 0 -0.085">
            <joint name="left_ankle" axis="0 -1 0" range="-0.7854 0.7854"/>
            <!-- Rounded sole (rubber pad, 2 cm radius), heel 3 cm behind and toe 6 cm ahead of the ankle,
                 2.7 cm below it: 0.05 kg. -->
            <geom name="left_foot" type="capsule" fromto="-0.01 0 -0.007 0.04 0 -0.007" size="0.02" mass="0.05" rgba="0.2 0.2 0.2 1"/>
          </body>
        </body>
      </body>

      <body name="right_thigh" pos="0 -0.045 0">
        <joint name="right_hip" axis="0 -1 0" range="-1.3963 1.3963"/>
        <geom name="right_thigh" type="capsule" fromto="0 0 0 0 0 -0.085" size="0.016" mass="0.15" rgba="0.9 0.9 0.9 1"/>
        <body name="right_shank" pos="0 0 -0.085">
          <joint name="right_knee" axis="0 1 0" range="-0.1745 1.3963"/>
          <geom name="right_shank" type="capsule" fromto="0 0 0 0 0 -0.085" size="0.013" mass="0.10" rgba="0.9 0.9 0.9 1"/>
          <body name="right_foot" pos="0 0 -0.085">
            <joint name="right_ankle" axis="0 -1 0" range="-0.7854 0.7854"/>
            <geom name="right_foot" type="capsule" fromto="-0.01 0 -0.007 0.04 0 -0.007" size="0.02" mass="0.05" rgba="0.2 0.2 0.2 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- One position actuator per servo, named like the servo in the config (bus.config.ServoCalibration.name)
       and like its joint. ctrlrange = the joint's mechanical range. Each actuator has its own group, so the
       plant switches one servo off (limp) through the option.disableactuator bit of that group. -->
  <actuator>
    <position name="left_hip" joint="left_hip" group="0" ctrlrange="-1.3963 1.3963"/>
    <position name="right_hip" joint="right_hip" group="1" ctrlrange="-1.3963 1.3963"/>
    <position name="left_knee" joint="left_knee" group="2" ctrlrange="-0.1745 1.3963"/>
    <position name="right_knee" joint="right_knee" group="3" ctrlrange="-0.1745 1.3963"/>
    <position name="left_ankle" joint="left_ankle" group="4" ctrlrange="-0.7854 0.7854"/>
    <position name="right_ankle" joint="right_ankle" group="5" ctrlrange="-0.7854 0.7854"/>
  </actuator>
</mujoco>
