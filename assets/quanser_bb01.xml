<!--
  The bench of Nascimento (2021): the Quanser BB01 ball & beam on an SRV02 servo, the plant alone.
  quanser_scene.xml adds the table, light and cameras. Every number here is one of
  ballbeam_env.params.BenchParams("quanser") or ballbeam_env.srv02.SRV02Params
  (tests/test_quanser.py checks the compiled model against them); where each comes from is in
  docs/quanser.md, "The preset's numbers".

  Frames: the beam lies along world x, every hinge axis along world y. The beam body's origin
  is the middle of the beam on the pivot's axis line, so x (the ball's position along the
  beam) is measured from the middle; the pivot is at x = -L/2 (the hinge's pos). A positive
  beam angle lowers the +x (lifted) end, so the ball accelerates toward +x.

  Closed kinematic chain (Nascimento (2021) Fig. 10): base (world) -> beam (hinge "beam_hinge" at
  the -x end); base -> servo_gear (hinge "servo_shaft", the SRV02's load shaft, theta) -> link
  (hinge "link_joint", the coupling link). The equality "linkage" (connect) joins the link's
  top to the beam's +x end, so alpha follows theta through the linkage, not through
  alpha = (d/L) theta. With the beam level the arm (lever arm d) is horizontal and the link
  vertical; theta > 0 turns the arm down and lowers the +x end (the project's sign for every
  bench, docs/interface.md).
-->
<mujoco model="ballbeam_quanser_bb01">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast" cone="pyramidal"
          impratio="10" noslip_iterations="0"/>

  <default>
    <default class="bb01">
      <geom contype="0" conaffinity="0" group="2"/>
      <joint damping="0" armature="0" frictionloss="0" solreflimit="0.004 1"
             solimplimit="0.99 0.999 0.0001"/>
      <!-- Stiff equalities (the closed chain and the hold are pin joints, metal on metal); they
           sit outside the bodies, so each names this class. -->
      <equality solref="0.004 1" solimp="0.99 0.999 0.0001"/>
      <default class="bb01_visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <!-- The two rails of the track (the steel rod and the wire-wound resistive strip): the
           only geoms the ball rolls on. Same contact settings as the UFPA bench (README). -->
      <default class="bb01_rail">
        <geom type="capsule" size="0.003175" contype="0" conaffinity="1" group="3" density="0"
              condim="3" friction="0.6 0 0" solref="0.004 1" solimp="0.99 0.999 0.0001"
              rgba="0.9 0.4 0.1 0.6"/>
      </default>
      <default class="bb01_end_stop">
        <geom type="box" contype="0" conaffinity="1" group="2" density="0" condim="3"
              friction="0.3 0 0" solref="0.004 1" solimp="0.99 0.999 0.0001"/>
      </default>
      <!-- The steel ball has the lowest friction of all, so each surface's own rules. -->
      <default class="bb01_ball">
        <geom type="sphere" contype="1" conaffinity="0" group="1" condim="3"
              friction="0.3 0 0" solref="0.004 1" solimp="0.99 0.999 0.0001"
              material="bb01_steel"/>
      </default>
      <site group="4" size="0.002" rgba="1 0 1 1"/>
    </default>
  </default>

  <asset>
    <material name="bb01_aluminium" rgba="0.74 0.76 0.78 1" specular="0.3" shininess="0.4"
              reflectance="0"/>
    <material name="bb01_steel" rgba="0.58 0.59 0.61 1" specular="0.6" shininess="0.8"
              reflectance="0"/>
    <material name="bb01_strip" rgba="0.10 0.10 0.11 1" reflectance="0"/>
    <material name="bb01_plastic" rgba="0.85 0.85 0.80 1" reflectance="0"/>
    <material name="bb01_servo_case" rgba="0.10 0.12 0.20 1" reflectance="0"/>
    <material name="bb01_base_plate" rgba="0.28 0.30 0.33 1" reflectance="0"/>
    <material name="bb01_marker" rgba="0.95 0.15 0.15 1" reflectance="0"/>
  </asset>

  <worldbody>
    <!-- The base: its origin is under the middle of the beam at the pivot's height, 200 mm
         above the table (visual layout, estimated). -->
    <body name="base" pos="0 0 0.200" childclass="bb01">
      <geom name="base_plate" class="bb01_visual" type="box" size="0.250 0.080 0.005"
            pos="0 0.040 -0.195" material="bb01_base_plate"/>
      <geom name="support_arm" class="bb01_visual" type="box" size="0.008 0.008 0.0975"
            pos="-0.21275 0 -0.0975" material="bb01_aluminium"/>
      <geom name="srv02_case" class="bb01_visual" type="box" size="0.050 0.045 0.065"
            pos="0.18735 0.090 -0.125" material="bb01_servo_case"/>

      <body name="beam">
        <!-- Pivoted at its -x end: x = -L/2 = -0.21275 m. The range is where the linkage puts
             the beam at the servo's -/+56 deg travel (BenchParams.tilt_range). -->
        <joint name="beam_hinge" type="hinge" axis="0 1 0" pos="-0.21275 0 0"
               range="-0.04838478066675306 0.050623749552736796"/>
        <site name="beam_frame" pos="0 0 0"/>

        <!-- The aluminium frame under the track carries the beam's 0.30 kg (estimated). -->
        <geom name="beam_frame_bar" type="box" size="0.21275 0.014 0.0055" pos="0 0 0.0113"
              mass="0.30" material="bb01_aluminium"/>
        <geom name="pivot_bracket" class="bb01_visual" type="box" size="0.010 0.012 0.009"
              pos="-0.21275 0 0.000" material="bb01_aluminium"/>
        <geom name="pivot_bolt" class="bb01_visual" type="cylinder" size="0.003 0.016"
              pos="-0.21275 0 0" zaxis="0 1 0" material="bb01_steel"/>
        <geom name="link_bracket" class="bb01_visual" type="box" size="0.006 0.0215 0.004"
              pos="0.21275 0.0175 0.004" material="bb01_aluminium"/>

        <!-- The track: the steel rod (front) and the wire-wound strip (back), axes 20 mm above
             the pivot axis and 15.875 mm apart, so the ball's contact points are 12.7 mm
             apart (effective rolling radius 11.0 mm). -->
        <geom name="rail_rod" class="bb01_rail" fromto="-0.200 -0.0079375 0.020 0.200 -0.0079375 0.020"/>
        <geom name="rail_strip" class="bb01_rail" fromto="-0.200 0.0079375 0.020 0.200 0.0079375 0.020"/>
        <geom name="rod_visual" class="bb01_visual" type="capsule" size="0.003175"
              fromto="-0.200 -0.0079375 0.020 0.200 -0.0079375 0.020" material="bb01_steel"/>
        <geom name="strip_visual" class="bb01_visual" type="capsule" size="0.003175"
              fromto="-0.200 0.0079375 0.020 0.200 0.0079375 0.020" material="bb01_strip"/>

        <!-- End blocks: faces at +-200 mm at the ball's centre height stop the ball. -->
        <geom name="end_left" class="bb01_end_stop" size="0.00635 0.014 0.012"
              pos="-0.20635 0 0.033748153285078" material="bb01_plastic"/>
        <geom name="end_right" class="bb01_end_stop" size="0.00635 0.014 0.012"
              pos="0.20635 0 0.033748153285078" material="bb01_plastic"/>
        <site name="end_left_face" pos="-0.200 0 0.033748153285078" zaxis="1 0 0"/>
        <site name="end_right_face" pos="0.200 0 0.033748153285078" zaxis="-1 0 0"/>

        <!-- Where the link joins the beam, behind the track at the +x end. -->
        <site name="link_anchor" pos="0.21275 0.035 0"/>

        <!-- Reference marker: the environment moves it along the beam to show x_ref. -->
        <site name="reference_marker" type="box" size="0.0020 0.0120 0.0010"
              pos="0 0 0.0360" group="1" material="bb01_marker"/>
      </body>

      <!-- The SRV02's load shaft, d = 25.4 mm left of the beam's +x end and l = 120 mm below
           it. Its armature is the SRV02's equivalent inertia at the load (motor rotor through
           the 70:1 gears plus the gears, Quanser config_servo, high gear): SRV02Params. -->
      <body name="servo_gear" pos="0.18735 0.035 -0.120">
        <joint name="servo_shaft" type="hinge" axis="0 1 0" armature="0.0017727635"/>
        <geom name="load_gear" class="bb01_visual" type="cylinder" size="0.03175 0.003"
              pos="0 0.006 0" zaxis="0 1 0" material="bb01_steel"/>
        <!-- The arm: the lever arm d from the shaft to the link's joint (Nascimento
             (2021), Eq. 4.8). -->
        <geom name="servo_arm" type="box" size="0.0127 0.002 0.004" pos="0.0127 0 0"
              mass="0.005" material="bb01_aluminium"/>

        <body name="link" pos="0.0254 0 0">
          <joint name="link_joint" type="hinge" axis="0 1 0"/>
          <geom name="link_bar" type="capsule" size="0.0025" fromto="0 0 0 0 0 0.120"
                mass="0.015" material="bb01_aluminium"/>
        </body>
      </body>
    </body>

    <body name="ball" pos="0 0 0.23374815328507798" childclass="bb01">
      <!-- Steel ball, R = 12.7 mm, 64 g (Nascimento (2021) Table 1). -->
      <freejoint name="ball_free"/>
      <geom name="ball" class="bb01_ball" size="0.0127" mass="0.064"/>
      <site name="ball_center" pos="0 0 0"/>
    </body>
  </worldbody>

  <tendon>
    <!-- The servo output shaft's angle (theta): the load shaft itself (no gear play here). -->
    <fixed name="horn">
      <joint joint="servo_shaft" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <!-- The closed chain: the link's top end is pinned to the beam's +x end. MuJoCo puts the
         beam's anchor where the link's is at qpos0 (beam level, arm horizontal, link up). -->
    <connect name="linkage" class="bb01" body1="link" body2="beam" anchor="0 0 0.120"/>
    <!-- set_beam_angle holds the beam (the chain follows). joint1 = polycoef[0] when joint2 is
         absent. -->
    <joint name="hold_beam" class="bb01" joint1="beam_hinge" polycoef="0 0 0 0 0"
           active="false"/>
  </equality>

  <actuator>
    <!-- The SRV02's position loop on the load shaft (a PD on the amplifier voltage, torque
         through the motor constants). Gains are zero until ballbeam_env.srv02.SRV02Model
         attaches and sets them from SRV02Params. -->
    <general name="servo" tendon="horn" gaintype="fixed" gainprm="0" biastype="affine"
             biasprm="0 0 0" ctrlrange="-1.5707963 1.5707963" forcerange="-1.2824 1.2824"/>
  </actuator>

  <sensor>
    <framepos name="ball_pos_beam" objtype="site" objname="ball_center" reftype="site"
              refname="beam_frame"/>
    <framelinvel name="ball_vel_beam" objtype="site" objname="ball_center" reftype="site"
                 refname="beam_frame"/>
    <jointpos name="beam_angle" joint="beam_hinge"/>
    <jointvel name="beam_rate" joint="beam_hinge"/>
    <tendonpos name="horn_angle" tendon="horn"/>
    <jointpos name="link_angle" joint="link_joint"/>
  </sensor>

  <keyframe>
    <!-- Beam level, arm horizontal, link vertical, ball at rest in the middle of the beam. -->
    <key name="level" qpos="0 0 0 0 0 0.23374815328507798 1 0 0 0"/>
  </keyframe>
</mujoco>
