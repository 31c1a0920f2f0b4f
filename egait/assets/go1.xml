<!--
  Unitree Go1, written for egait from the published physical facts in robots/go1.md
  (kinematics, inertials, joint ranges and motor limits of MuJoCo Menagerie's unitree_go1,
  commit 785e57b). Primitive geometry only: no meshes, no external files.

  Meant to be <include>d by a scene (go1_scene.xml); it also loads on its own.

  Order: bodies, qpos, qvel and actuators all follow the Unitree SDK motor order
  FR, FL, RR, RL, each (hip/abduction, thigh, calf) = egait.robots.GO1.joint_names.
-->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="go1">
      <!--
        Joint dynamics. egait drives the joints with an explicit PD torque law
        tau = Kp (q* - q) - Kd qdot (Kd = 0.5), as the authors' Isaac Gym setup does, whose
        URDF has zero joint damping and friction. So the model has damping 0 and frictionloss 0:
        Menagerie's damping of 2 N.m.s/rad would add a second, hidden damper that eats the
        23.7 N.m torque budget at high joint speed, and frictionloss adds constraint rows to
        every MJX solver step. Armature 0.01 (reflected rotor inertia) is kept from Menagerie.
      -->
      <joint axis="0 1 0" armature="0.01" damping="0" frictionloss="0"/>
      <!--
        Collision primitives: drawn in group 3 and physically inert (contype 0, conaffinity 0).
        Only the foot spheres touch the floor; egait detects trunk/hip/thigh/calf ground contact
        geometrically against the flat floor, which is far cheaper in MJX than more contact pairs.
      -->
      <geom type="capsule" group="3" contype="0" conaffinity="0" condim="1" friction="0.6" margin="0.001"
        rgba="0.85 0.45 0.1 1"/>
      <motor gear="1" ctrllimited="true"/>
      <site group="5" rgba="1 0 0 1"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.863 0.863"/>
        <motor ctrlrange="-23.7 23.7"/>
        <geom type="cylinder" rgba="0.25 0.25 0.28 1"/>
      </default>
      <default class="hip">
        <joint range="-0.686 4.501"/>
        <motor ctrlrange="-23.7 23.7"/>
        <geom rgba="0.85 0.45 0.1 1"/>
      </default>
      <default class="knee">
        <joint range="-2.818 -0.888"/>
        <motor ctrlrange="-35.55 35.55"/>
        <geom rgba="0.6 0.6 0.62 1"/>
      </default>
      <default class="trunk">
        <geom type="box" rgba="0.15 0.15 0.17 1"/>
      </default>
      <!--
        Foot: the only geom that collides (with the floor: contype 1, conaffinity 0, so feet never
        collide with each other). Priority 1 makes foot-floor contacts use the foot's friction,
        solimp and condim. condim 3 (pyramidal-cone sliding friction) instead of Menagerie's 6:
        torsional and rolling friction would add solver rows in MJX. The soft solimp of the data
        sheet approximates the rubber foot.
      -->
      <default class="foot">
        <geom type="sphere" size="0.023" pos="0 0 -0.213" priority="1" solimp="0.015 1 0.031" condim="3"
          friction="0.8 0.02 0.01" contype="1" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
        <site type="sphere" size="0.023" pos="0 0 -0.213"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.445" childclass="go1">
      <freejoint/>
      <inertial mass="5.204" pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 0.708996"
        diaginertia="0.0716565 0.0630105 0.0168101"/>
      <camera name="track" pos="0 -1 0.8" xyaxes="1 0 0 0 1 1" mode="trackcom"/>
      <site name="imu" pos="0 0 0"/>
      <site name="head" pos="0.3 0 0" size="0.02"/>
      <geom class="trunk" size="0.125 0.04 0.057"/>
      <geom class="trunk" type="cylinder" size="0.058 0.125" pos="0 -0.04 0" quat="1 0 1 0"/>
      <geom class="trunk" type="cylinder" size="0.058 0.125" pos="0 0.04 0" quat="1 0 1 0"/>
      <geom class="trunk" size="0.005 0.06 0.05" pos="0.25 0 0"/>
      <geom class="trunk" type="capsule" size="0.009 0.035" pos="0.25 0.06 -0.01"/>
      <geom class="trunk" type="capsule" size="0.009 0.035" pos="0.25 -0.06 -0.01"/>
      <geom class="trunk" type="capsule" size="0.01 0.06" pos="0.25 0 -0.05" quat="1 1 0 0"/>
      <geom class="trunk" type="capsule" size="0.021 0.052" pos="0.255 0 0.0355" quat="1 1 0 0"/>

      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial mass="0.68" pos="-0.0049166 0.00762615 -8.865e-05" quat="0.507341 0.514169 0.495027 0.482891"
          diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom class="abduction" size="0.046 0.02" pos="0 -0.045 0" quat="1 1 0 0"/>
        <geom class="abduction" size="0.031 0.02" pos="0 -0.065 0" quat="1 1 0 0"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial mass="1.009" pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383"
            diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FR_thigh_joint" class="hip"/>
          <geom class="hip" size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
          <geom class="hip" size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
          <geom class="hip" size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial mass="0.195862" pos="0.00429862 0.000976676 -0.146197"
              quat="0.691246 0.00357467 0.00511118 0.722592" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom class="knee" size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
            <geom class="knee" size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
            <geom name="FR" class="foot"/>
            <site name="FR" class="foot"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial mass="0.68" pos="-0.0049166 -0.00762615 -8.865e-05" quat="0.482891 0.495027 0.514169 0.507341"
          diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom class="abduction" size="0.046 0.02" pos="0 0.045 0" quat="1 1 0 0"/>
        <geom class="abduction" size="0.031 0.02" pos="0 0.065 0" quat="1 1 0 0"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial mass="1.009" pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243"
            diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FL_thigh_joint" class="hip"/>
          <geom class="hip" size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
          <geom class="hip" size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
          <geom class="hip" size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial mass="0.195862" pos="0.00429862 0.000976676 -0.146197"
              quat="0.691246 0.00357467 0.00511118 0.722592" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom class="knee" size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
            <geom class="knee" size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
            <geom name="FL" class="foot"/>
            <site name="FL" class="foot"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial mass="0.68" pos="0.0049166 0.00762615 -8.865e-05" quat="0.495027 0.482891 0.507341 0.514169"
          diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom class="abduction" size="0.046 0.02" pos="0 -0.045 0" quat="1 1 0 0"/>
        <geom class="abduction" size="0.031 0.02" pos="0 -0.065 0" quat="1 1 0 0"/>
        <geom class="abduction" size="0.046 0.02" pos="0 0 0" quat="1 1 0 0"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial mass="1.009" pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383"
            diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RR_thigh_joint" class="hip"/>
          <geom class="hip" size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
          <geom class="hip" size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
          <geom class="hip" size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial mass="0.195862" pos="0.00429862 0.000976676 -0.146197"
              quat="0.691246 0.00357467 0.00511118 0.722592" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom class="knee" size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
            <geom class="knee" size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
            <geom name="RR" class="foot"/>
            <site name="RR" class="foot"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial mass="0.68" pos="0.0049166 -0.00762615 -8.865e-05" quat="0.514169 0.507341 0.482891 0.495027"
          diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom class="abduction" size="0.046 0.02" pos="0 0.045 0" quat="1 1 0 0"/>
        <geom class="abduction" size="0.031 0.02" pos="0 0.065 0" quat="1 1 0 0"/>
        <geom class="abduction" size="0.046 0.02" pos="0 0 0" quat="1 1 0 0"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial mass="1.009" pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243"
            diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RL_thigh_joint" class="hip"/>
          <geom class="hip" size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
          <geom class="hip" size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
          <geom class="hip" size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial mass="0.195862" pos="0.00429862 0.000976676 -0.146197"
              quat="0.691246 0.00357467 0.00511118 0.722592" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom class="knee" size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
            <geom class="knee" size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
            <geom name="RL" class="foot"/>
            <site name="RL" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Torque motors in SDK order; ctrl is the joint torque (N.m), clipped to the motor limits. -->
  <actuator>
    <motor name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <motor name="FR_thigh" joint="FR_thigh_joint" class="hip"/>
    <motor name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <motor name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <motor name="FL_thigh" joint="FL_thigh_joint" class="hip"/>
    <motor name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <motor name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <motor name="RR_thigh" joint="RR_thigh_joint" class="hip"/>
    <motor name="RR_calf" joint="RR_calf_joint" class="knee"/>
    <motor name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <motor name="RL_thigh" joint="RL_thigh_joint" class="hip"/>
    <motor name="RL_calf" joint="RL_calf_joint" class="knee"/>
  </actuator>

  <!-- No <sensor> elements: they cost time in every MJX step; egait computes IMU values itself. -->

  <keyframe>
    <!-- walk-these-ways default pose, trunk 1.5 cm above the height at which the feet touch (0.3248 m) -->
    <key name="home"
      qpos="0 0 0.34 1 0 0 0 -0.1 0.8 -1.5 0.1 0.8 -1.5 -0.1 1.0 -1.5 0.1 1.0 -1.5"/>
  </keyframe>
</mujoco>
