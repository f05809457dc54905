<!--
  vslog servo scene: a neutral grey room, an "unknown" orange object on a grey stand, and a
  small blue marker for camera tests. The object and the stand are static bodies; the backend
  places them at reset so that the object's centroid site sits at Scenario.object_in_e in the
  rig frame F_e of the home pose (see sim/robosuite/env.py). No skybox, no textures, matte
  materials: cheap to render on llvmpipe and easy to segment.
-->
<mujoco model="vslog_servo_arena">
  <asset>
    <material name="vslog_floor_mat" rgba="0.55 0.55 0.53 1" reflectance="0" specular="0" shininess="0"/>
    <material name="vslog_wall_mat" rgba="0.72 0.72 0.70 1" reflectance="0" specular="0" shininess="0"/>
    <material name="vslog_stand_mat" rgba="0.35 0.35 0.37 1" reflectance="0" specular="0.1" shininess="0.1"/>
    <!-- one saturated hue, no specular: shading changes V only, the hue stays segmentable -->
    <material name="vslog_object_mat" rgba="1.0 0.35 0.0 1" reflectance="0" specular="0" shininess="0"/>
    <material name="vslog_marker_mat" rgba="0.0 0.2 1.0 1" reflectance="0" specular="0" shininess="0" emission="1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" pos="0 0 0" size="4 4 0.125" condim="3" group="1" material="vslog_floor_mat"/>
    <geom name="vslog_wall_front" type="box" pos="3.2 0 1.5" size="0.02 4 1.5" contype="0" conaffinity="0" group="1" material="vslog_wall_mat"/>
    <geom name="vslog_wall_left" type="box" pos="0.6 3.2 1.5" size="4 0.02 1.5" contype="0" conaffinity="0" group="1" material="vslog_wall_mat"/>
    <geom name="vslog_wall_right" type="box" pos="0.6 -3.2 1.5" size="4 0.02 1.5" contype="0" conaffinity="0" group="1" material="vslog_wall_mat"/>
    <light name="vslog_sun" pos="0.5 0.5 3.0" dir="0.1 -0.1 -1" directional="true" castshadow="false" diffuse="0.7 0.7 0.7" specular="0 0 0" ambient="0.25 0.25 0.25"/>
    <camera mode="fixed" name="frontview" pos="2.4 -1.2 1.3" xyaxes="0.45 0.89 0 -0.25 0.13 0.96"/>

    <!-- the object: a centrally symmetric cluster (pairs at +p / -p with equal radii) so that its
         silhouette centroid projects close to the centroid site from any viewpoint -->
    <body name="vslog_object" pos="1.4 0 0.5" quat="0.9239 0.2 0.3 0.1">
      <site name="vslog_object_centroid" pos="0 0 0" size="0.002" group="5"/>
      <geom name="vslog_object_core" type="ellipsoid" size="0.026 0.021 0.030" material="vslog_object_mat" contype="0" conaffinity="0" group="1"/>
      <geom name="vslog_object_lobe1a" type="sphere" pos="0.026 0.010 0.014" size="0.017" material="vslog_object_mat" contype="0" conaffinity="0" group="1"/>
      <geom name="vslog_object_lobe1b" type="sphere" pos="-0.026 -0.010 -0.014" size="0.017" material="vslog_object_mat" contype="0" conaffinity="0" group="1"/>
      <geom name="vslog_object_lobe2a" type="sphere" pos="-0.010 0.026 -0.018" size="0.015" material="vslog_object_mat" contype="0" conaffinity="0" group="1"/>
      <geom name="vslog_object_lobe2b" type="sphere" pos="0.010 -0.026 0.018" size="0.015" material="vslog_object_mat" contype="0" conaffinity="0" group="1"/>
      <geom name="vslog_object_lobe3a" type="capsule" fromto="0.012 -0.014 0.026 0.020 -0.004 0.040" size="0.011" material="vslog_object_mat" contype="0" conaffinity="0" group="1"/>
      <geom name="vslog_object_lobe3b" type="capsule" fromto="-0.012 0.014 -0.026 -0.020 0.004 -0.040" size="0.011" material="vslog_object_mat" contype="0" conaffinity="0" group="1"/>
      <geom name="vslog_object_plate" type="box" size="0.034 0.006 0.014" quat="0.9659 0 0.2588 0" material="vslog_object_mat" contype="0" conaffinity="0" group="1"/>
    </body>
    <!-- the stand: its pole length is set with the object's height at reset -->
    <body name="vslog_stand" pos="1.4 0 0">
      <geom name="vslog_stand_foot" type="cylinder" pos="0 0 0.01" size="0.09 0.01" material="vslog_stand_mat" group="1"/>
      <geom name="vslog_stand_pole" type="cylinder" pos="0 0 0.22" size="0.012 0.21" material="vslog_stand_mat" group="1"/>
      <geom name="vslog_stand_top" type="cylinder" pos="0 0 0.435" size="0.03 0.005" material="vslog_stand_mat" group="1"/>
    </body>
    <!-- a 4 mm self-lit marker for the projection tests; parked under the floor -->
    <body name="vslog_marker" pos="0 0 -5">
      <geom name="vslog_marker_geom" type="sphere" size="0.004" material="vslog_marker_mat" contype="0" conaffinity="0" group="1"/>
    </body>
  </worldbody>
</mujoco>
