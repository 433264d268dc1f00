<mujoco model="mjx_bird_$name">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="$timestep" gravity="0 0 $gravity_z" density="0"
          viscosity="0" integrator="Euler" jacobian="sparse" solver="CG" tolerance="1e-5"
          iterations="$iterations"$ls_iterations>
    <flag $flags/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" group="1"/>
  </default>
  <visual>
    <global offwidth="1280" offheight="720"/><headlight ambient="0.4 0.4 0.4"/>
    <!-- fractions of the model extent (400 m with the 2 km ground): clip 4 cm-2 km, fog 25-400 m -->
    <map znear="0.0001" zfar="5" fogstart="0.0625" fogend="1" haze="0.4"/>
    <rgba fog="0.88 0.92 0.97 1"/>
  </visual>
  <custom>
    <!-- Eq. (12) for the renderer's tail fan: phi = gain q15 + u_bar_14 (u_bar_14 in rad) -->
    <numeric name="tail_phi" data="$tail_phi"/>
  </custom>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.42 0.52 0.36" rgb2="0.36 0.46 0.31"
             width="512" height="512"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.42 0.62 0.86"
             rgb2="0.88 0.92 0.97" width="64" height="384"/>
    <material name="ground" texture="grid" texrepeat="400 400"/>
    <material name="bone" rgba="0.93 0.93 0.95 1"/>
    <material name="feather" rgba="0.95 0.95 0.97 1"/>
    <material name="mantle" rgba="0.6 0.64 0.7 1" specular="0.15"/>
    <material name="primaries" rgba="0.08 0.08 0.09 1" specular="0.3"/>
    <material name="body" rgba="0.92 0.92 0.95 1"/>
    <material name="beak" rgba="0.95 0.75 0.2 1"/>
    <material name="eye" rgba="0.03 0.03 0.03 1" specular="0.8" shininess="0.9"/>
  </asset>
  <worldbody>
    <light pos="0 0 30" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="2000 2000 0.1" material="ground" group="0"/>$perch
    $trunk
  </worldbody>
  <actuator>$actuators</actuator>$contact
</mujoco>
