<!--
  Bioloid-like humanoid (ROBOTIS Bioloid Premium, type A) for the MuJoCo preview.

  Joint names, axes and limits match resources/robots/bioloid.toml
  (tests/test_mujoco_model.py fails if one is edited without the other).

  Frame: z up, the robot faces +x, its left is +y. Every body has the identity
  orientation at the rest pose (all joint angles 0): arms hanging, elbows
  straight, standing straight. Joint angle signs (robot joint frame, as in the
  profile):
    shoulder pitch +  raises the arm forward      (axis -y, both sides)
    shoulder roll  +  lifts it sideways, outward  (axis -x right, +x left)
    elbow          +  flexes, forearm forward     (axis -y)
    hip yaw        +  turns the toes outward      (axis -z right, +z left)
    hip roll       +  swings the leg outward      (axis -x right, +x left)
    hip pitch      +  bends forward (thigh up)    (axis -y)
    knee           +  flexes, shin backward       (axis +y)
    ankle pitch    +  toes up                     (axis -y)
    ankle roll     +  lifts the foot's outer edge (axis -x right, +x left)
  So a squat keeping the feet flat is hip pitch a, knee 2a, ankle pitch a.

  The torso is welded to the world (no free joint), so the preview shows the
  commanded pose without falling over; the feet hover 2 mm above the floor and
  robot geoms do not collide (the preview is a pose viewer, not a balance sim).
  Sizes: AX-12A servo 32 x 50 x 40 mm, 55 g; about 42 cm tall.

  Position actuators: one per joint, ctrlrange = the profile's limits in
  radians, force limited to the AX-12A's 1.5 N m stall torque.

  Retargeting (the profile's [retarget] table) reads the arm chains from this
  model at the zero pose: joint axes, the upper arm from the shoulder roll
  joint to the elbow joint, the forearm from the elbow to the r_wrist/l_wrist
  sites (group 5: not drawn).
-->
<mujoco model="bioloid">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="1920" offheight="1080" azimuth="150" elevation="-15"/>
    <quality shadowsize="1024"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
    <map znear="0.01"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.82 0.84 0.86" rgb2="0.70 0.72 0.75"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0"/>
    <texture name="sky" type="skybox" builtin="gradient" width="64" height="64"
             rgb1="0.55 0.65 0.78" rgb2="0.93 0.95 0.98"/>
    <material name="servo" rgba="0.13 0.13 0.14 1" specular="0.4" shininess="0.5"/>
    <material name="bracket" rgba="0.78 0.79 0.81 1" specular="0.6" shininess="0.7"/>
    <material name="shell" rgba="0.16 0.36 0.70 1" specular="0.3"/>
    <material name="eye" rgba="0.95 0.15 0.10 1" emission="0.6"/>
  </asset>

  <default>
    <joint damping="0.01" armature="0.0005" frictionloss="0.005"/>
    <geom contype="0" conaffinity="0"/>
    <position kp="40" kv="0.6" forcerange="-1.5 1.5"/>
    <default class="servo">
      <geom type="box" material="servo" mass="0.055"/>
    </default>
    <default class="bracket">
      <geom type="box" material="bracket" mass="0.01"/>
    </default>
    <default class="limb">
      <geom type="capsule" material="bracket" mass="0.01"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.6 -0.5 1.2" dir="-0.5 0.4 -1" diffuse="0.7 0.7 0.7" castshadow="true"/>
    <geom name="floor" type="plane" size="1 1 0.05" material="floor"/>

    <camera name="front_side" pos="0.66 -0.34 0.42" mode="targetbody" target="torso" fovy="45"/>
    <camera name="front" pos="0.75 0 0.26" mode="targetbody" target="torso" fovy="45"/>
    <camera name="side" pos="0 -0.75 0.26" mode="targetbody" target="torso" fovy="45"/>

    <!-- Torso origin: the pelvis line at the hip yaw axes' height. -->
    <body name="torso" pos="0 0 0.249">
      <geom name="torso_shell" type="box" pos="0 0 0.06" size="0.035 0.055 0.05" material="shell" mass="0.35"/>
      <geom name="chest_plate" class="bracket" pos="0.037 0 0.07" size="0.003 0.035 0.03"/>
      <geom name="pelvis" class="bracket" pos="0 0 0.005" size="0.03 0.05 0.008"/>
      <geom name="neck" type="cylinder" pos="0 0 0.115" size="0.008 0.006" material="servo" mass="0.01"/>
      <body name="head" pos="0 0 0.12">
        <geom name="head" type="box" pos="0 0 0.022" size="0.022 0.026 0.022" material="shell" mass="0.05"/>
        <geom name="visor" type="box" pos="0.021 0 0.026" size="0.003 0.02 0.008" material="servo" mass="0.001"/>
        <geom name="r_eye" type="sphere" pos="0.024 -0.01 0.026" size="0.004" material="eye" mass="0.001"/>
        <geom name="l_eye" type="sphere" pos="0.024 0.01 0.026" size="0.004" material="eye" mass="0.001"/>
      </body>

      <!-- Right arm -->
      <body name="r_shoulder" pos="0 -0.063 0.095">
        <joint name="r_shoulder_pitch" axis="0 -1 0" range="-60 150"/>
        <geom name="r_shoulder_servo" class="servo" pos="0 -0.012 0" size="0.02 0.012 0.016"/>
        <body name="r_upper_arm" pos="0 -0.03 -0.005">
          <joint name="r_shoulder_roll" axis="-1 0 0" range="-15 100"/>
          <geom name="r_upper_arm_servo" class="servo" pos="0 -0.004 -0.035" size="0.016 0.02 0.025"/>
          <geom name="r_upper_arm_frame" class="bracket" pos="0 -0.004 -0.005" size="0.018 0.022 0.004"/>
          <body name="r_forearm" pos="0 -0.004 -0.07">
            <joint name="r_elbow" axis="0 -1 0" range="0 130"/>
            <geom name="r_forearm_bar" class="limb" fromto="0 0 -0.005 0 0 -0.07" size="0.011"/>
            <geom name="r_hand" class="bracket" pos="0 0 -0.08" size="0.012 0.008 0.014"/>
            <site name="r_wrist" pos="0 0 -0.07" size="0.004" group="5"/>
          </body>
        </body>
      </body>

      <!-- Left arm (mirror image) -->
      <body name="l_shoulder" pos="0 0.063 0.095">
        <joint name="l_shoulder_pitch" axis="0 -1 0" range="-60 150"/>
        <geom name="l_shoulder_servo" class="servo" pos="0 0.012 0" size="0.02 0.012 0.016"/>
        <body name="l_upper_arm" pos="0 0.03 -0.005">
          <joint name="l_shoulder_roll" axis="1 0 0" range="-15 100"/>
          <geom name="l_upper_arm_servo" class="servo" pos="0 0.004 -0.035" size="0.016 0.02 0.025"/>
          <geom name="l_upper_arm_frame" class="bracket" pos="0 0.004 -0.005" size="0.018 0.022 0.004"/>
          <body name="l_forearm" pos="0 0.004 -0.07">
            <joint name="l_elbow" axis="0 -1 0" range="0 130"/>
            <geom name="l_forearm_bar" class="limb" fromto="0 0 -0.005 0 0 -0.07" size="0.011"/>
            <geom name="l_hand" class="bracket" pos="0 0 -0.08" size="0.012 0.008 0.014"/>
            <site name="l_wrist" pos="0 0 -0.07" size="0.004" group="5"/>
          </body>
        </body>
      </body>

      <!-- Right leg: yaw, then the roll/pitch servo pair, thigh, shin, ankle pair, foot -->
      <body name="r_hip" pos="0 -0.035 -0.01">
        <joint name="r_hip_yaw" axis="0 0 -1" range="-30 30"/>
        <geom name="r_hip_yaw_servo" class="servo" pos="0 0 -0.012" size="0.02 0.016 0.012"/>
        <body name="r_hip_block" pos="0 0 -0.045">
          <joint name="r_hip_roll" axis="-1 0 0" range="-20 20"/>
          <geom name="r_hip_roll_servo" class="servo" pos="0 0 0.012" size="0.025 0.016 0.012"/>
          <body name="r_thigh" pos="0 0 0">
            <joint name="r_hip_pitch" axis="0 -1 0" range="-30 60"/>
            <geom name="r_hip_pitch_servo" class="servo" pos="0 0 -0.008" size="0.016 0.02 0.012"/>
            <geom name="r_thigh_frame" class="bracket" pos="0 0 -0.042" size="0.017 0.022 0.022"/>
            <body name="r_shin" pos="0 0 -0.075">
              <joint name="r_knee" axis="0 1 0" range="0 90"/>
              <geom name="r_knee_servo" class="servo" pos="0 0 -0.02" size="0.016 0.02 0.025"/>
              <geom name="r_shin_frame" class="bracket" pos="0 0 -0.058" size="0.017 0.022 0.013"/>
              <body name="r_ankle" pos="0 0 -0.075">
                <joint name="r_ankle_pitch" axis="0 -1 0" range="-30 30"/>
                <geom name="r_ankle_pitch_servo" class="servo" pos="0 0 -0.006" size="0.016 0.02 0.012"/>
                <body name="r_foot" pos="0 0 -0.03">
                  <joint name="r_ankle_roll" axis="-1 0 0" range="-20 20"/>
                  <geom name="r_ankle_roll_servo" class="servo" pos="0 0 0.009" size="0.025 0.016 0.011"/>
                  <geom name="r_sole" class="bracket" pos="0.01 -0.004 -0.0075" size="0.052 0.032 0.0045" mass="0.03"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- Left leg (mirror image) -->
      <body name="l_hip" pos="0 0.035 -0.01">
        <joint name="l_hip_yaw" axis="0 0 1" range="-30 30"/>
        <geom name="l_hip_yaw_servo" class="servo" pos="0 0 -0.012" size="0.02 0.016 0.012"/>
        <body name="l_hip_block" pos="0 0 -0.045">
          <joint name="l_hip_roll" axis="1 0 0" range="-20 20"/>
          <geom name="l_hip_roll_servo" class="servo" pos="0 0 0.012" size="0.025 0.016 0.012"/>
          <body name="l_thigh" pos="0 0 0">
            <joint name="l_hip_pitch" axis="0 -1 0" range="-30 60"/>
            <geom name="l_hip_pitch_servo" class="servo" pos="0 0 -0.008" size="0.016 0.02 0.012"/>
            <geom name="l_thigh_frame" class="bracket" pos="0 0 -0.042" size="0.017 0.022 0.022"/>
            <body name="l_shin" pos="0 0 -0.075">
              <joint name="l_knee" axis="0 1 0" range="0 90"/>
              <geom name="l_knee_servo" class="servo" pos="0 0 -0.02" size="0.016 0.02 0.025"/>
              <geom name="l_shin_frame" class="bracket" pos="0 0 -0.058" size="0.017 0.022 0.013"/>
              <body name="l_ankle" pos="0 0 -0.075">
                <joint name="l_ankle_pitch" axis="0 -1 0" range="-30 30"/>
                <geom name="l_ankle_pitch_servo" class="servo" pos="0 0 -0.006" size="0.016 0.02 0.012"/>
                <body name="l_foot" pos="0 0 -0.03">
                  <joint name="l_ankle_roll" axis="1 0 0" range="-20 20"/>
                  <geom name="l_ankle_roll_servo" class="servo" pos="0 0 0.009" size="0.025 0.016 0.011"/>
                  <geom name="l_sole" class="bracket" pos="0.01 0.004 -0.0075" size="0.052 0.032 0.0045" mass="0.03"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- ctrlrange in radians = the profile's [min_deg, max_deg] * pi / 180. -->
  <actuator>
    <position name="r_shoulder_pitch" joint="r_shoulder_pitch" ctrlrange="-1.0471976 2.6179939"/>
    <position name="l_shoulder_pitch" joint="l_shoulder_pitch" ctrlrange="-1.0471976 2.6179939"/>
    <position name="r_shoulder_roll" joint="r_shoulder_roll" ctrlrange="-0.2617994 1.7453293"/>
    <position name="l_shoulder_roll" joint="l_shoulder_roll" ctrlrange="-0.2617994 1.7453293"/>
    <position name="r_elbow" joint="r_elbow" ctrlrange="0 2.2689280"/>
    <position name="l_elbow" joint="l_elbow" ctrlrange="0 2.2689280"/>
    <position name="r_hip_yaw" joint="r_hip_yaw" ctrlrange="-0.5235988 0.5235988"/>
    <position name="l_hip_yaw" joint="l_hip_yaw" ctrlrange="-0.5235988 0.5235988"/>
    <position name="r_hip_roll" joint="r_hip_roll" ctrlrange="-0.3490659 0.3490659"/>
    <position name="l_hip_roll" joint="l_hip_roll" ctrlrange="-0.3490659 0.3490659"/>
    <position name="r_hip_pitch" joint="r_hip_pitch" ctrlrange="-0.5235988 1.0471976"/>
    <position name="l_hip_pitch" joint="l_hip_pitch" ctrlrange="-0.5235988 1.0471976"/>
    <position name="r_knee" joint="r_knee" ctrlrange="0 1.5707963"/>
    <position name="l_knee" joint="l_knee" ctrlrange="0 1.5707963"/>
    <position name="r_ankle_pitch" joint="r_ankle_pitch" ctrlrange="-0.5235988 0.5235988"/>
    <position name="l_ankle_pitch" joint="l_ankle_pitch" ctrlrange="-0.5235988 0.5235988"/>
    <position name="r_ankle_roll" joint="r_ankle_roll" ctrlrange="-0.3490659 0.3490659"/>
    <position name="l_ankle_roll" joint="l_ankle_roll" ctrlrange="-0.3490659 0.3490659"/>
  </actuator>
</mujoco>
