<!--
  OP3-class servo humanoid (ROBOTIS OP3 proportions), 20 hinge joints, one XM430-W350 each.

  Derivation: link frames, joint axes and offsets are the OP3 joint table of
  ROBOTIS-OP3 (OP3.robot, op3_kinematics_dynamics.cpp); link masses are the OP3's; each
  link's inertia is that of a uniform box of the link's rough size (sizes noted per body);
  geometry is primitives (boxes and capsules) instead of meshes. Joint ranges are the ROBOTIS
  software limits and must equal configs/op3.toml (a test checks). Actuators: position servos
  with kp 21.1 N m/rad and a force range of the XM430-W350 stall torque (4.1 N m at 12 V);
  joint damping, armature and friction loss as identified for the OP3 in MuJoCo Menagerie.
  Soles and contact: each foot is the two overlapping boxes of MuJoCo Menagerie's
  robotis_op3/op3.xml (google-deepmind/mujoco_menagerie), 127 x 56 mm ("l_foot", "r_foot")
  and 114 x 78 mm ("l_foot_wide", "r_foot_wide"), 10 mm thick with the sole face 30.5 mm
  below the ankle roll axis; contact solref 0.004 (time constant [s], damping ratio 1) as in
  that model. The sole geoms have priority 1, so their solref and friction apply to
  foot-floor contacts. See sim/README.md.

  Frames: X forward, Y left, Z up. The root body "torso" floats (free joint "root"); its
  origin is the pelvis point, midway between the hip yaw axes, 0.279 m above the soles at
  the zero pose. At the zero pose the legs are straight and the arms point sideways.
  Sites: pelvis, imu, l/r_hand, and per foot l/r_sole (sole centre), l/r_heel, l/r_toe.
  Actuators are named after their joints.
-->
<mujoco model="op3">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <asset>
    <material name="body" rgba="0.22 0.22 0.24 1"/>
    <material name="servo" rgba="0.08 0.08 0.08 1"/>
    <material name="shell" rgba="0.82 0.82 0.85 1"/>
    <material name="accent" rgba="0.15 0.35 0.75 1"/>
  </asset>

  <default>
    <default class="op3">
      <joint damping="1.084" armature="0.045" frictionloss="0.03"/>
      <position kp="21.1" forcerange="-4.1 4.1" inheritrange="1"/>
      <site group="5" size="0.006" rgba="0.9 0.2 0.2 1"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" material="shell" mass="0"/>
        <default class="servo">
          <geom type="box" material="servo"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" mass="0" condim="3" friction="0.8 0.005 0.0001" solref="0.004 1"
          rgba="0.5 0.6 0.7 0.4"/>
        <default class="foot">
          <geom type="box" size="0.0635 0.028 0.005" priority="1" friction="1.0 0.005 0.0001"/>
          <default class="foot_wide">
            <geom size="0.057 0.039 0.005"/>
          </default>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="torso" pos="0 0 0.3" childclass="op3">
      <freejoint name="root"/>
      <!-- box 0.09 x 0.10 x 0.13 m -->
      <inertial pos="-0.012 0 0.07" mass="1.349" diaginertia="0.003024 0.00281 0.002035"/>
      <geom name="torso_visual" class="visual" type="box" pos="-0.012 0 0.07" size="0.045 0.05 0.065"/>
      <geom name="chest_plate" class="visual" type="box" pos="0.034 0 0.09" size="0.003 0.035 0.03" material="accent"/>
      <geom name="torso" class="collision" type="box" pos="-0.012 0 0.07" size="0.045 0.05 0.065"/>
      <site name="pelvis" pos="0 0 0"/>
      <site name="imu" pos="-0.012 0 0.07"/>

      <!-- head -->
      <body name="head_pan_link" pos="-0.001 0 0.1365">
        <!-- box 0.025 x 0.035 x 0.025 m -->
        <inertial pos="0 0 0.01" mass="0.0118" diaginertia="1.819e-06 1.229e-06 1.819e-06"/>
        <joint name="head_pan" axis="0 0 1" range="-1.571 1.571"/>
        <geom class="servo" pos="0 0 0.012" size="0.012 0.017 0.012"/>
        <body name="head_tilt_link" pos="0.010 0.019 0.0285">
          <!-- box 0.08 x 0.09 x 0.07 m -->
          <inertial pos="0.005 -0.019 0.03" mass="0.1363" diaginertia="0.0001477 0.0001283 0.0001647"/>
          <joint name="head_tilt" axis="0 -1 0" range="-1.571 1.571"/>
          <geom name="head_visual" class="visual" type="box" pos="0.005 -0.019 0.035" size="0.04 0.045 0.035"/>
          <geom name="eyes" class="visual" type="capsule" fromto="0.046 -0.039 0.035 0.046 0.001 0.035" size="0.008" material="accent"/>
          <geom name="head" class="collision" type="box" pos="0.005 -0.019 0.035" size="0.04 0.045 0.035"/>
          <camera name="egocentric" pos="0.05 -0.019 0.035" xyaxes="0 -1 0 0 0 1" fovy="60"/>
        </body>
      </body>

      <!-- right arm -->
      <body name="r_sho_pitch_link" pos="-0.001 -0.06 0.111">
        <!-- box 0.025 x 0.025 x 0.035 m -->
        <inertial pos="0 -0.014 -0.005" mass="0.0118" diaginertia="1.819e-06 1.819e-06 1.229e-06"/>
        <joint name="r_sho_pitch" axis="0 -1 0" range="-1.571 1.571"/>
        <geom class="servo" pos="0.009 -0.014 -0.005" size="0.012 0.012 0.016"/>
        <body name="r_sho_roll_link" pos="0.019 -0.0285 -0.010">
          <!-- box 0.035 x 0.09 x 0.045 m -->
          <inertial pos="-0.019 -0.045 0" mass="0.1776" diaginertia="0.0001498 4.81e-05 0.000138"/>
          <joint name="r_sho_roll" axis="-1 0 0" range="-1.571 0.942"/>
          <geom class="visual" type="capsule" fromto="-0.019 -0.012 0 -0.019 -0.078 0" size="0.018"/>
          <geom class="servo" pos="-0.019 -0.075 0" size="0.018 0.014 0.019"/>
          <geom name="r_upper_arm" class="collision" type="capsule" fromto="-0.019 -0.015 0 -0.019 -0.075 0" size="0.018"/>
          <body name="r_el_link" pos="0 -0.0904 -0.0001">
            <!-- box 0.03 x 0.15 x 0.03 m -->
            <inertial pos="-0.019 -0.07 0" mass="0.0413" diaginertia="8.054e-05 6.195e-06 8.054e-05"/>
            <joint name="r_el" axis="1 0 0" range="-1.571 1.571"/>
            <geom class="visual" type="capsule" fromto="-0.019 -0.01 0 -0.019 -0.13 0" size="0.015"/>
            <geom class="visual" type="sphere" pos="-0.019 -0.14 0" size="0.017" material="accent"/>
            <geom name="r_forearm" class="collision" type="capsule" fromto="-0.019 -0.02 0 -0.019 -0.14 0" size="0.015"/>
            <site name="r_hand" pos="-0.019 -0.15 0"/>
          </body>
        </body>
      </body>

      <!-- left arm -->
      <body name="l_sho_pitch_link" pos="-0.001 0.06 0.111">
        <inertial pos="0 0.014 -0.005" mass="0.0118" diaginertia="1.819e-06 1.819e-06 1.229e-06"/>
        <joint name="l_sho_pitch" axis="0 1 0" range="-1.571 1.571"/>
        <geom class="servo" pos="0.009 0.014 -0.005" size="0.012 0.012 0.016"/>
        <body name="l_sho_roll_link" pos="0.019 0.0285 -0.010">
          <inertial pos="-0.019 0.045 0" mass="0.1776" diaginertia="0.0001498 4.81e-05 0.000138"/>
          <joint name="l_sho_roll" axis="-1 0 0" range="-0.942 1.571"/>
          <geom class="visual" type="capsule" fromto="-0.019 0.012 0 -0.019 0.078 0" size="0.018"/>
          <geom class="servo" pos="-0.019 0.075 0" size="0.018 0.014 0.019"/>
          <geom name="l_upper_arm" class="collision" type="capsule" fromto="-0.019 0.015 0 -0.019 0.075 0" size="0.018"/>
          <body name="l_el_link" pos="0 0.0904 -0.0001">
            <inertial pos="-0.019 0.07 0" mass="0.0413" diaginertia="8.054e-05 6.195e-06 8.054e-05"/>
            <joint name="l_el" axis="1 0 0" range="-1.571 1.571"/>
            <geom class="visual" type="capsule" fromto="-0.019 0.01 0 -0.019 0.13 0" size="0.015"/>
            <geom class="visual" type="sphere" pos="-0.019 0.14 0" size="0.017" material="accent"/>
            <geom name="l_forearm" class="collision" type="capsule" fromto="-0.019 0.02 0 -0.019 0.14 0" size="0.015"/>
            <site name="l_hand" pos="-0.019 0.15 0"/>
          </body>
        </body>
      </body>

      <!-- right leg -->
      <body name="r_hip_yaw_link" pos="0 -0.035 0">
        <!-- box 0.03 x 0.03 x 0.02 m -->
        <inertial pos="0 0 -0.012" mass="0.0118" diaginertia="1.278e-06 1.278e-06 1.77e-06"/>
        <joint name="r_hip_yaw" axis="0 0 -1" range="-1.414 1.414"/>
        <geom class="servo" pos="0 0 -0.008" size="0.015 0.015 0.006"/>
        <body name="r_hip_roll_link" pos="-0.024 0 -0.0285">
          <!-- box 0.065 x 0.035 x 0.045 m: the roll and pitch servos -->
          <inertial pos="0.012 0 -0.01" mass="0.1789" diaginertia="4.845e-05 9.318e-05 8.125e-05"/>
          <joint name="r_hip_roll" axis="-1 0 0" range="-0.942 0.942"/>
          <geom class="servo" pos="0.012 0 -0.01" size="0.0325 0.0175 0.0225"/>
          <geom name="r_hip_block" class="collision" type="box" pos="0.012 0 -0.01" size="0.0325 0.0175 0.0225"/>
          <body name="r_hip_pitch_link" pos="0.0241 -0.019 0">
            <!-- box 0.04 x 0.04 x 0.11 m -->
            <inertial pos="0 0.019 -0.06" mass="0.1154" diaginertia="0.0001317 0.0001317 3.077e-05"/>
            <joint name="r_hip_pitch" axis="0 -1 0" range="-1.257 1.257"/>
            <geom class="visual" type="capsule" fromto="0 0.019 -0.025 0 0.019 -0.085" size="0.021"/>
            <geom name="r_thigh" class="collision" type="capsule" fromto="0 0.019 -0.03 0 0.019 -0.08" size="0.02"/>
            <body name="r_knee_link" pos="0 0 -0.11015">
              <!-- box 0.035 x 0.035 x 0.11 m -->
              <inertial pos="0 0.019 -0.055" mass="0.0402" diaginertia="4.464e-05 4.464e-05 8.208e-06"/>
              <joint name="r_knee" axis="0 -1 0" range="-2.199 0.314"/>
              <geom class="servo" type="cylinder" fromto="0 0.002 0 0 0.036 0" size="0.014"/>
              <geom class="visual" type="capsule" fromto="0 0.019 -0.025 0 0.019 -0.085" size="0.018"/>
              <geom name="r_shin" class="collision" type="capsule" fromto="0 0.019 -0.03 0 0.019 -0.08" size="0.018"/>
              <body name="r_ank_pitch_link" pos="0 0 -0.110">
                <!-- box 0.065 x 0.035 x 0.045 m: the pitch and roll servos -->
                <inertial pos="-0.012 0.019 0.01" mass="0.1789" diaginertia="4.845e-05 9.318e-05 8.125e-05"/>
                <joint name="r_ank_pitch" axis="0 1 0" range="-1.414 1.414"/>
                <geom class="servo" pos="-0.012 0.019 0.01" size="0.0325 0.0175 0.0225"/>
                <geom name="r_ankle_block" class="collision" type="box" pos="-0.012 0.019 0.01" size="0.0325 0.0175 0.0225"/>
                <body name="r_ank_roll_link" pos="-0.0241 0.019 0">
                  <!-- box 0.127 x 0.056 x 0.02 m; soles 127 x 56 and 114 x 78 mm -->
                  <inertial pos="0.024 -0.013 -0.022" mass="0.0693" diaginertia="2.042e-05 9.545e-05 0.0001113"/>
                  <joint name="r_ank_roll" axis="1 0 0" range="-1.414 1.414"/>
                  <geom class="visual" type="box" pos="0.024 -0.013 -0.0255" size="0.0635 0.028 0.005" material="accent"/>
                  <geom class="visual" type="box" pos="0.024 -0.0125 -0.0255" size="0.057 0.039 0.005" material="accent"/>
                  <geom class="visual" type="box" pos="0.024 0 -0.016" size="0.02 0.018 0.005"/>
                  <geom name="r_foot" class="foot" pos="0.024 -0.013 -0.0255"/>
                  <geom name="r_foot_wide" class="foot_wide" pos="0.024 -0.0125 -0.0255"/>
                  <site name="r_sole" pos="0.024 -0.013 -0.0305"/>
                  <site name="r_heel" pos="-0.0395 -0.013 -0.0305"/>
                  <site name="r_toe" pos="0.0875 -0.013 -0.0305"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- left leg -->
      <body name="l_hip_yaw_link" pos="0 0.035 0">
        <inertial pos="0 0 -0.012" mass="0.0118" diaginertia="1.278e-06 1.278e-06 1.77e-06"/>
        <joint name="l_hip_yaw" axis="0 0 -1" range="-1.414 1.414"/>
        <geom class="servo" pos="0 0 -0.008" size="0.015 0.015 0.006"/>
        <body name="l_hip_roll_link" pos="-0.024 0 -0.0285">
          <inertial pos="0.012 0 -0.01" mass="0.1789" diaginertia="4.845e-05 9.318e-05 8.125e-05"/>
          <joint name="l_hip_roll" axis="-1 0 0" range="-0.942 0.942"/>
          <geom class="servo" pos="0.012 0 -0.01" size="0.0325 0.0175 0.0225"/>
          <geom name="l_hip_block" class="collision" type="box" pos="0.012 0 -0.01" size="0.0325 0.0175 0.0225"/>
          <body name="l_hip_pitch_link" pos="0.0241 0.019 0">
            <inertial pos="0 -0.019 -0.06" mass="0.1154" diaginertia="0.0001317 0.0001317 3.077e-05"/>
            <joint name="l_hip_pitch" axis="0 1 0" range="-1.257 1.257"/>
            <geom class="visual" type="capsule" fromto="0 -0.019 -0.025 0 -0.019 -0.085" size="0.021"/>
            <geom name="l_thigh" class="collision" type="capsule" fromto="0 -0.019 -0.03 0 -0.019 -0.08" size="0.02"/>
            <body name="l_knee_link" pos="0 0 -0.11015">
              <inertial pos="0 -0.019 -0.055" mass="0.0402" diaginertia="4.464e-05 4.464e-05 8.208e-06"/>
              <joint name="l_knee" axis="0 1 0" range="-0.314 2.199"/>
              <geom class="servo" type="cylinder" fromto="0 -0.002 0 0 -0.036 0" size="0.014"/>
              <geom class="visual" type="capsule" fromto="0 -0.019 -0.025 0 -0.019 -0.085" size="0.018"/>
              <geom name="l_shin" class="collision" type="capsule" fromto="0 -0.019 -0.03 0 -0.019 -0.08" size="0.018"/>
              <body name="l_ank_pitch_link" pos="0 0 -0.110">
                <inertial pos="-0.012 -0.019 0.01" mass="0.1789" diaginertia="4.845e-05 9.318e-05 8.125e-05"/>
                <joint name="l_ank_pitch" axis="0 -1 0" range="-1.414 1.414"/>
                <geom class="servo" pos="-0.012 -0.019 0.01" size="0.0325 0.0175 0.0225"/>
                <geom name="l_ankle_block" class="collision" type="box" pos="-0.012 -0.019 0.01" size="0.0325 0.0175 0.0225"/>
                <body name="l_ank_roll_link" pos="-0.0241 -0.019 0">
                  <inertial pos="0.024 0.013 -0.022" mass="0.0693" diaginertia="2.042e-05 9.545e-05 0.0001113"/>
                  <joint name="l_ank_roll" axis="1 0 0" range="-1.414 1.414"/>
                  <geom class="visual" type="box" pos="0.024 0.013 -0.0255" size="0.0635 0.028 0.005" material="accent"/>
                  <geom class="visual" type="box" pos="0.024 0.0125 -0.0255" size="0.057 0.039 0.005" material="accent"/>
                  <geom class="visual" type="box" pos="0.024 0 -0.016" size="0.02 0.018 0.005"/>
                  <geom name="l_foot" class="foot" pos="0.024 0.013 -0.0255"/>
                  <geom name="l_foot_wide" class="foot_wide" pos="0.024 0.0125 -0.0255"/>
                  <site name="l_sole" pos="0.024 0.013 -0.0305"/>
                  <site name="l_heel" pos="-0.0395 0.013 -0.0305"/>
                  <site name="l_toe" pos="0.0875 0.013 -0.0305"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="op3" name="r_sho_pitch" joint="r_sho_pitch"/>
    <position class="op3" name="l_sho_pitch" joint="l_sho_pitch"/>
    <position class="op3" name="r_sho_roll" joint="r_sho_roll"/>
    <position class="op3" name="l_sho_roll" joint="l_sho_roll"/>
    <position class="op3" name="r_el" joint="r_el"/>
    <position class="op3" name="l_el" joint="l_el"/>
    <position class="op3" name="r_hip_yaw" joint="r_hip_yaw"/>
    <position class="op3" name="l_hip_yaw" joint="l_hip_yaw"/>
    <position class="op3" name="r_hip_roll" joint="r_hip_roll"/>
    <position class="op3" name="l_hip_roll" joint="l_hip_roll"/>
    <position class="op3" name="r_hip_pitch" joint="r_hip_pitch"/>
    <position class="op3" name="l_hip_pitch" joint="l_hip_pitch"/>
    <position class="op3" name="r_knee" joint="r_knee"/>
    <position class="op3" name="l_knee" joint="l_knee"/>
    <position class="op3" name="r_ank_pitch" joint="r_ank_pitch"/>
    <position class="op3" name="l_ank_pitch" joint="l_ank_pitch"/>
    <position class="op3" name="r_ank_roll" joint="r_ank_roll"/>
    <position class="op3" name="l_ank_roll" joint="l_ank_roll"/>
    <position class="op3" name="head_pan" joint="head_pan"/>
    <position class="op3" name="head_tilt" joint="head_tilt"/>
  </actuator>
</mujoco>
