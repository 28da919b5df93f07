<!-- Atlas on flat ground: 1 kHz physics, a floor and a light. -->
<mujoco model="atlas_scene">
  <include file="atlas.xml"/>
  <!-- Semi-implicit Euler with explicit damping: the joints' damping (0.1 to ~1 N m s/rad against 0.01 to
       0.05 kg m^2 of armature) needs no implicit integration at 1 ms, and then v' = v + qacc dt exactly,
       so a perfect accelerometer integrates to the simulated velocity. -->
  <option timestep="0.001" integrator="Euler">
    <flag eulerdamp="disable"/>
  </option>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1="0.32 0.36 0.40" rgb2="0.26 0.29 0.33"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.05"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="0.1 0.12 0.15" width="256" height="256"/>
  </asset>
  <worldbody>
    <light name="sun" pos="2 -2 5" dir="-0.3 0.3 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="1" friction="1.0 0.005 0.0001"/>
  </worldbody>
</mujoco>
