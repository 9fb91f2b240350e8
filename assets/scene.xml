<!--
  The scene around the UFPA bench: table, light and a camera that frames the whole beam.
  Offscreen settings are chosen for fast software rendering (OSMesa, docs/rendering.md): no
  shadows, no reflections, no multisampling, no textures (no skybox, a plain table), a coarse
  table grid and fewer sphere/cylinder slices; a flat backdrop box instead of the sky.
-->
<mujoco model="ballbeam_ufpa_scene">
  <include file="ballbeam.xml"/>

  <statistic center="0 0 0.20" extent="0.45"/>

  <visual>
    <global offwidth="640" offheight="480" azimuth="90" elevation="-10"/>
    <quality shadowsize="0" offsamples="0" numslices="16" numstacks="8"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.40 0.40 0.40" specular="0.1 0.1 0.1"/>
    <map znear="0.01"/>
  </visual>

  <asset>
    <!-- Untextured: a texture (the checker, a skybox) costs OSMesa a textured pass. -->
    <material name="table" rgba="0.46 0.38 0.30 1" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.3 -0.8 1.2" dir="-0.25 0.6 -1" castshadow="false"
           diffuse="0.5 0.5 0.5"/>
    <!-- A blue-grey wall behind the bench instead of a skybox: one quad, and the lit
         aluminium stands out against it. -->
    <geom name="backdrop" type="box" size="5.0 0.01 2.5" pos="0 1.0 2.0" rgba="0.34 0.41 0.50 1"
          contype="0" conaffinity="0"/>
    <!-- The table: the ball lands here if it is thrown off the beam. The third size is
         the rendering grid spacing: 0.5 m draws 8 x 8 quads. -->
    <geom name="table" type="plane" size="2.0 2.0 0.5" material="table" contype="0"
          conaffinity="1" condim="3" friction="0.4 0 0"/>
    <!-- Front view along +y from 14 deg above, 0.81 m from a point 10 mm below the hinge:
         the 600 mm beam spans 88 % of the frame's width (tests/test_rendering.py), the sensors
         just inside it, and the view sees into the channel and onto the servo. -->
    <camera name="front" pos="0 -0.7859 0.3860" xyaxes="1 0 0 0 0.2419 0.9703" fovy="35"/>
    <camera name="perspective" pos="0.55 -0.75 0.55" xyaxes="0.81 0.59 0 -0.33 0.45 0.83"
            fovy="45"/>
  </worldbody>
</mujoco>
