<!--
  ANYbotics ANYmal C, written for egait from the published physical facts in robots/anymal_c.md
  (kinematics, inertials, joint ranges and motor limits of MuJoCo Menagerie's anybotics_anymal_c,
  commit d82891f, itself converted from the ANYbotics URDF). Primitive geometry only: no meshes,
  no external files. Body frames, inertials and joint axes are those of the source (rotated
  frames), copied unchanged.

  Meant to be <include>d by a scene (anymal_c_scene.xml); it also loads on its own.

  Order: bodies, qpos, qvel and actuators all follow egait's leg order right-front, left-front,
  right-hind, left-hind (RF, LF, RH, LH), each (HAA, HFE, KFE) = egait.robots.ANYMAL_C.joint_names,
  so that, as for Go1 (FR, FL, RR, RL), the hips are at indices 0, 3, 6, 9. (Menagerie orders the
  legs LF, RF, LH, RH.)

  Sign convention (data sheet section 4): expressed in the base frame every HAA axis is +x and
  every HFE and KFE axis is +y, for all four legs, so one set of signs holds for the whole robot.
-->
<mujoco model="anymal_c">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="anymal_c">
      <!--
        Joint dynamics. egait drives the joints with an explicit PD torque law
        tau = Kp (q* - q) - Kd qdot (Kp 80, Kd 2), as legged_gym does, whose URDF has zero joint
        damping and friction. So the model has damping 0 and frictionloss 0: Menagerie's damping 1
        and frictionloss 0.1 would be a second, hidden D gain on top of Kd and would add constraint
        rows to every MJX solver step. Armature 0: neither source gives one (Menagerie sets none,
        legged_gym's asset armature is 0), and without a stated rotor inertia we do not invent one;
        the links are heavy enough (shank 0.59 kg, thigh 3.07 kg) for the explicit PD law to be
        stable at dt 0.005 s without it.
      -->
      <joint armature="0" damping="0" frictionloss="0"/>
      <!--
        Collision primitives: drawn in group 3 and physically inert (contype 0, conaffinity 0).
        Only the foot spheres touch the floor; egait detects base/hip/thigh/shank ground contact
        geometrically against the flat floor, which is far cheaper in MJX than more contact pairs
        (this also makes Menagerie's base-thigh <exclude>s unnecessary).
      -->
      <geom type="cylinder" group="3" contype="0" conaffinity="0" rgba="0.8 0.1 0.1 1"/>
      <motor gear="1" ctrllimited="true" ctrlrange="-80 80"/>
      <site group="5" rgba="1 0 0 1"/>
      <default class="base">
        <geom rgba="0.2 0.2 0.22 1"/>
      </default>
      <default class="hip">
        <geom rgba="0.55 0.55 0.58 1"/>
      </default>
      <default class="shank">
        <geom rgba="0.15 0.15 0.15 1"/>
      </default>
      <!--
        Foot: the only geom that collides (with the floor: contype 1, conaffinity 0, so feet never
        collide with each other). Priority 1 makes foot-floor contacts use the foot's friction,
        solimp and condim. condim 3 (pyramidal-cone sliding friction) instead of Menagerie's 6:
        torsional and rolling friction would add solver rows in MJX. The soft solimp of the data
        sheet approximates the rubber foot.
      -->
      <default class="foot">
        <geom type="sphere" size="0.03" priority="1" solimp="0.015 1 0.03" condim="3" friction="0.8 0.02 0.01"
          contype="1" conaffinity="0" rgba="0.1 0.1 0.1 1"/>
        <site type="sphere" size="0.03"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Menagerie places the base at quat 0 0 0 1 (facing -x); here it faces +x in qpos0, as in its keyframes. -->
    <body name="base" pos="0 0 0.62" childclass="anymal_c">
      <freejoint/>
      <inertial mass="19.2035" pos="0.0025 0 0.0502071" quat="0.5 0.5 0.5 0.5"
        diaginertia="0.639559 0.624031 0.217374"/>
      <camera name="track" pos="0 -2 1" xyaxes="1 0 0 0 1 2" mode="trackcom"/>
      <!-- IMU at the base origin, axes = base axes (egait expresses all base quantities in this frame) -->
      <site name="imu" pos="0 0 0"/>
      <geom class="base" type="box" size="0.29 0.07 0.09"/>
      <geom class="base" size="0.09 0.0725" pos="0.2175 0.07 0" quat="1 0 1 0"/>
      <geom class="base" size="0.09 0.0725" pos="-0.2175 0.07 0" quat="1 0 1 0"/>
      <geom class="base" size="0.09 0.0725" pos="0.2175 -0.07 0" quat="1 0 1 0"/>
      <geom class="base" size="0.09 0.0725" pos="-0.2175 -0.07 0" quat="1 0 1 0"/>
      <geom class="base" type="box" size="0.055 0.07 0.09" pos="0.4695 0 0"/>
      <geom class="base" size="0.09 0.055" pos="0.4695 0.07 0" quat="1 0 1 0"/>
      <geom class="base" size="0.09 0.055" pos="0.4695 -0.07 0" quat="1 0 1 0"/>
      <geom class="base" type="box" size="0.055 0.07 0.09" pos="-0.4695 0 0" quat="0 0 0 1"/>
      <geom class="base" size="0.09 0.055" pos="-0.4695 -0.07 0" quat="0 -1 0 1"/>
      <geom class="base" size="0.09 0.055" pos="-0.4695 0.07 0" quat="0 -1 0 1"/>
      <geom class="base" size="0.07 0.06" pos="-0.364 0 0.1335"/>

      <body name="RF_HIP" pos="0.2999 -0.104 0" quat="0.258819 -0.965926 0 0">
        <inertial mass="2.781" pos="0.0567633 0.015294 -0.00829784" quat="0.13524 0.679072 0.127985 0.710065"
          diaginertia="0.00585928 0.0049205 0.00329064"/>
        <joint name="RF_HAA" axis="1 0 0" range="-0.49 0.72"/>
        <geom class="hip" size="0.05 0.07" pos="0.0599 0.0119598 -0.006905"
          quat="-0.353553 0.612372 0.612372 0.353553"/>
        <body name="RF_THIGH" pos="0.0599 0.0725816 -0.041905" quat="0.183013 0.683013 0.683013 -0.183013">
          <inertial mass="3.071" pos="0.0308147 4.64995e-05 -0.245696" quat="0.992775 -0.00512735 -0.0806685 0.0886811"
            diaginertia="0.0302511 0.0298933 0.0041845"/>
          <joint name="RF_HFE" axis="-1 0 0" range="-9.42478 9.42478"/>
          <geom size="0.065 0.04" pos="0.04 0 0" quat="0.5 0.5 0.5 0.5"/>
          <geom type="box" size="0.0375 0.03 0.141314" pos="0.03 0 -0.141314" quat="1 0 0 1"/>
          <geom size="0.05 0.07" pos="0.0303 0 -0.285" quat="1 0 1 0"/>
          <body name="RF_SHANK" pos="0.1003 0 -0.285">
            <inertial mass="0.58842" pos="0.005462 0.0612528 -0.0806598" quat="0.992934 0.115904 -0.00105487 0.0254421"
              diaginertia="0.0101637 0.00923838 0.00111927"/>
            <joint name="RF_KFE" axis="-1 0 0" range="-9.42478 9.42478"/>
            <geom class="shank" size="0.06 0.02" pos="0.02 0 0" quat="0.5 0.5 0.5 0.5"/>
            <geom class="shank" type="box" size="0.057499 0.03375 0.019" pos="0.02 0.057499 0" quat="0.5 0.5 0.5 0.5"/>
            <geom class="shank" size="0.0175 0.141252" pos="0.01305 0.08795 -0.168985" quat="1 0 0 1"/>
            <geom name="RF_FOOT" class="foot" pos="0.01305 0.08795 -0.31547" quat="1 0 0 1"/>
            <site name="RF_FOOT" class="foot" pos="0.01305 0.08795 -0.31547"/>
          </body>
        </body>
      </body>

      <body name="LF_HIP" pos="0.2999 0.104 0" quat="0.258819 0.965926 0 0">
        <inertial mass="2.781" pos="0.0566606 -0.015294 -0.00829784" quat="-0.127978 0.709783 -0.135278 0.679359"
          diaginertia="0.00585729 0.00491868 0.00329081"/>
        <joint name="LF_HAA" axis="1 0 0" range="-0.72 0.49"/>
        <geom class="hip" size="0.05 0.07" pos="0.0599 -0.0119598 -0.006905"
          quat="-0.353553 -0.612372 0.612372 -0.353553"/>
        <body name="LF_THIGH" pos="0.0599 -0.0725816 -0.041905" quat="0.183013 -0.683013 0.683013 0.183013">
          <inertial mass="3.071" pos="0.0308147 4.64995e-05 -0.245696" quat="0.993166 -0.00515309 -0.0806592 0.0841972"
            diaginertia="0.03025 0.0298943 0.00418465"/>
          <joint name="LF_HFE" axis="1 0 0" range="-9.42478 9.42478"/>
          <geom size="0.065 0.04" pos="0.04 0 0" quat="0.5 0.5 -0.5 -0.5"/>
          <geom type="box" size="0.0375 0.03 0.141314" pos="0.03 0 -0.141314" quat="1 0 0 -1"/>
          <geom size="0.05 0.07" pos="0.0303 0 -0.285" quat="1 0 1 0"/>
          <body name="LF_SHANK" pos="0.1003 0 -0.285">
            <inertial mass="0.58842" pos="0.005462 -0.0612528 -0.0806598" quat="0.992934 -0.115904 -0.00105487 -0.0254421"
              diaginertia="0.0101637 0.00923838 0.00111927"/>
            <joint name="LF_KFE" axis="1 0 0" range="-9.42478 9.42478"/>
            <geom class="shank" size="0.06 0.02" pos="0.02 0 0" quat="0.5 0.5 -0.5 -0.5"/>
            <geom class="shank" type="box" size="0.057499 0.03375 0.019" pos="0.02 -0.057499 0" quat="0.5 0.5 -0.5 -0.5"/>
            <geom class="shank" size="0.0175 0.141252" pos="0.01305 -0.08795 -0.168985" quat="1 0 0 -1"/>
            <geom name="LF_FOOT" class="foot" pos="0.01305 -0.08795 -0.31547" quat="1 0 0 -1"/>
            <site name="LF_FOOT" class="foot" pos="0.01305 -0.08795 -0.31547"/>
          </body>
        </body>
      </body>

      <body name="RH_HIP" pos="-0.2999 -0.104 0" quat="0 0 -0.965926 -0.258819">
        <inertial mass="2.781" pos="0.0566606 -0.015294 -0.00829784" quat="-0.127978 0.709783 -0.135278 0.679359"
          diaginertia="0.00585729 0.00491868 0.00329081"/>
        <joint name="RH_HAA" axis="-1 0 0" range="-0.49 0.72"/>
        <geom class="hip" size="0.05 0.07" pos="0.0599 -0.0119598 -0.006905"
          quat="0.353553 0.612372 -0.612372 0.353553"/>
        <body name="RH_THIGH" pos="0.0599 -0.0725816 -0.041905" quat="-0.183013 0.683013 -0.683013 -0.183013">
          <inertial mass="3.071" pos="0.0308147 4.64995e-05 -0.245696" quat="0.993166 -0.00515309 -0.0806592 0.0841972"
            diaginertia="0.03025 0.0298943 0.00418465"/>
          <joint name="RH_HFE" axis="-1 0 0" range="-9.42478 9.42478"/>
          <geom size="0.065 0.04" pos="0.04 0 0" quat="0.5 0.5 0.5 0.5"/>
          <geom type="box" size="0.0375 0.03 0.141314" pos="0.03 0 -0.141314" quat="1 0 0 1"/>
          <geom size="0.05 0.07" pos="0.0303 0 -0.285" quat="1 0 1 0"/>
          <body name="RH_SHANK" pos="0.1003 0 -0.285">
            <inertial mass="0.58842" pos="0.005462 -0.0612528 -0.0806598" quat="0.992934 -0.115904 -0.00105487 -0.0254421"
              diaginertia="0.0101637 0.00923838 0.00111927"/>
            <joint name="RH_KFE" axis="-1 0 0" range="-9.42478 9.42478"/>
            <geom class="shank" size="0.06 0.02" pos="0.02 0 0" quat="0.5 0.5 0.5 0.5"/>
            <geom class="shank" type="box" size="0.057499 0.03375 0.019" pos="0.02 -0.057499 0" quat="0.5 0.5 0.5 0.5"/>
            <geom class="shank" size="0.0175 0.141252" pos="0.01305 -0.08795 -0.168985" quat="1 0 0 1"/>
            <geom name="RH_FOOT" class="foot" pos="0.01305 -0.08795 -0.31547" quat="1 0 0 1"/>
            <site name="RH_FOOT" class="foot" pos="0.01305 -0.08795 -0.31547"/>
          </body>
        </body>
      </body>

      <body name="LH_HIP" pos="-0.2999 0.104 0" quat="0 0 0.965926 -0.258819">
        <inertial mass="2.781" pos="0.0567633 0.015294 -0.00829784" quat="0.13524 0.679072 0.127985 0.710065"
          diaginertia="0.00585928 0.0049205 0.00329064"/>
        <joint name="LH_HAA" axis="-1 0 0" range="-0.72 0.49"/>
        <geom class="hip" size="0.05 0.07" pos="0.0599 0.0119598 -0.006905"
          quat="-0.353553 0.612372 0.612372 0.353553"/>
        <body name="LH_THIGH" pos="0.0599 0.0725816 -0.041905" quat="0.183013 0.683013 0.683013 -0.183013">
          <inertial mass="3.071" pos="0.0308147 4.64995e-05 -0.245696" quat="0.992775 -0.00512735 -0.0806685 0.0886811"
            diaginertia="0.0302511 0.0298933 0.0041845"/>
          <joint name="LH_HFE" axis="1 0 0" range="-9.42478 9.42478"/>
          <geom size="0.065 0.04" pos="0.04 0 0" quat="0.5 0.5 -0.5 -0.5"/>
          <geom type="box" size="0.0375 0.03 0.141314" pos="0.03 0 -0.141314" quat="1 0 0 -1"/>
          <geom size="0.05 0.07" pos="0.0303 0 -0.285" quat="1 0 1 0"/>
          <body name="LH_SHANK" pos="0.1003 0 -0.285">
            <inertial mass="0.58842" pos="0.005462 0.0612528 -0.0806598" quat="0.992934 0.115904 -0.00105487 0.0254421"
              diaginertia="0.0101637 0.00923838 0.00111927"/>
            <joint name="LH_KFE" axis="1 0 0" range="-9.42478 9.42478"/>
            <geom class="shank" size="0.06 0.02" pos="0.02 0 0" quat="0.5 0.5 -0.5 -0.5"/>
            <geom class="shank" type="box" size="0.057499 0.03375 0.019" pos="0.02 0.057499 0" quat="0.5 0.5 -0.5 -0.5"/>
            <geom class="shank" size="0.0175 0.141252" pos="0.01305 0.08795 -0.168985" quat="1 0 0 -1"/>
            <geom name="LH_FOOT" class="foot" pos="0.01305 0.08795 -0.31547" quat="1 0 0 -1"/>
            <site name="LH_FOOT" class="foot" pos="0.01305 0.08795 -0.31547"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Torque motors, RF, LF, RH, LH x (HAA, HFE, KFE); ctrl is the joint torque (N.m), limit 80 N.m. -->
  <actuator>
    <motor name="RF_HAA" joint="RF_HAA" class="anymal_c"/>
    <motor name="RF_HFE" joint="RF_HFE" class="anymal_c"/>
    <motor name="RF_KFE" joint="RF_KFE" class="anymal_c"/>
    <motor name="LF_HAA" joint="LF_HAA" class="anymal_c"/>
    <motor name="LF_HFE" joint="LF_HFE" class="anymal_c"/>
    <motor name="LF_KFE" joint="LF_KFE" class="anymal_c"/>
    <motor name="RH_HAA" joint="RH_HAA" class="anymal_c"/>
    <motor name="RH_HFE" joint="RH_HFE" class="anymal_c"/>
    <motor name="RH_KFE" joint="RH_KFE" class="anymal_c"/>
    <motor name="LH_HAA" joint="LH_HAA" class="anymal_c"/>
    <motor name="LH_HFE" joint="LH_HFE" class="anymal_c"/>
    <motor name="LH_KFE" joint="LH_KFE" class="anymal_c"/>
  </actuator>

  <!-- No <sensor> elements: they cost time in every MJX step; egait computes IMU values itself. -->

  <keyframe>
    <!-- legged_gym default pose (HFE +-0.4, KFE -+0.8); base 1.6 cm above the height at which the feet touch (0.5488 m) -->
    <key name="home"
      qpos="0 0 0.565 1 0 0 0 0 0.4 -0.8 0 0.4 -0.8 0 -0.4 0.8 0 -0.4 0.8"/>
  </keyframe>
</mujoco>
