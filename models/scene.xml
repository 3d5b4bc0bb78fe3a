<!-- Scene for torchtexture's physical check: floor, light, materials. Z is up (MuJoCo).
     torchtexture.physics adds the humanoid built from a Skeleton with MjSpec and moves the
     floor plane (geom "floor") to the take's floor height. -->
<mujoco model="torchtexture_scene">
  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="120" elevation="-20"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0"
             width="512" height="3072"/>
    <texture name="grid" type="2d" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.2"/>
    <material name="body" rgba="0.8 0.6 0.4 1"/>
    <material name="foot" rgba="0.3 0.3 0.8 1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <!-- contype 0 / conaffinity 3: the floor touches feet (contype 1) and, in the dynamic
         check, the rest of the body (contype 2); nothing else collides. -->
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="0"
          conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
  </worldbody>
</mujoco>
