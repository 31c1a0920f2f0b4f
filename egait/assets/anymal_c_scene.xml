<!-- ANYmal C on a flat floor: the scene egait trains and evaluates in (egait.robots.ANYMAL_C.mjcf). -->
<mujoco model="anymal_c scene">
  <compiler angle="radian" autolimits="true"/>
  <include file="anymal_c.xml"/>

  <!--
    MJX speed settings, as MuJoCo Playground uses them for Go1 (the same for every egait robot):
    one Newton iteration with at most 5 line-search steps (warm-started, enough for feet-only
    contact), pyramidal friction cones (cheaper constraint rows than elliptic ones), and the plain
    Euler integrator with eulerdamp disabled: the joints have no damping to integrate implicitly,
    and with eulerdamp on MJX would still re-factorise M + h*D in every step.
    impratio 100 (as in Menagerie's Go1 and ANYmal models, and its anymal_c_mjx.xml, which pairs it
    with exactly these MJX settings) makes the friction rows 100x stiffer than the normal ones; it
    costs nothing per step. Without it MuJoCo's soft pyramidal friction lets the feet creep
    outwards under a PD-held stance: the default-pose Go1 splays to a 0.241 m trunk and ANYmal C
    collapses to 0.25 m (knees at floor level) within 2 s.
    timestep 0.005 s = legged_gym's sim dt; with decimation 4 the policy runs at 50 Hz.
  -->
  <option timestep="0.005" iterations="1" ls_iterations="5" cone="pyramidal" impratio="100" integrator="Euler">
    <flag eulerdamp="disable"/>
  </option>

  <statistic center="0 0 0.3" extent="1.2"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="120" elevation="-20"/>
  </visual>

  <!-- procedural textures only, no image files -->
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <!-- contype/conaffinity 1: the floor collides with the foot spheres (contype 1) and nothing else -->
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" contype="1" conaffinity="1"/>
  </worldbody>
</mujoco>
