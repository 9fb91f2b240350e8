<!--
  The UFPA ball & beam bench of Côrte Real (2021): the plant alone. scene.xml adds floor, light and
  camera. Every number here is one of ballbeam_env.params.BenchParams (tests/test_model.py checks
  the compiled model against it); where each number comes from is in assets/README.md.

  Frames: the beam lies along world x, the hinge axis is world y. A positive beam angle lowers
  the +x end (the right sensor's end), so the ball accelerates toward +x: x'' = +K sin(theta).
  The beam body's origin is on the hinge axis; x of the ball is measured from there along the
  beam (0 at the middle of the beam).

  Kinematic chain: chassis (world) -> beam (hinge "beam_hinge", the +-20 deg mechanical stop is
  its range) -> servo output gear "horn" (hinge "gear_play", +-1.7 deg of gear backlash). The
  servo drives the horn's absolute angle, the fixed tendon "horn" = beam_hinge + gear_play.
  Without a servo attached the play is locked (equality "play_lock") and the beam can be held by
  the equality "hold_beam".
-->
<mujoco model="ballbeam_ufpa">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" gravity="0 0 -9.8" integrator="implicitfast" cone="pyramidal"
          impratio="10" noslip_iterations="0"/>

  <!-- The GS-5515MG's state lives in each MjData's userdata (ballbeam_env.servo_kernel, N_STATE
       fields) and its parameters in the numeric "ballbeam_servo" (N_PARAMS), so that every copy
       of the data carries its servo. Its first number is servo_kernel.BENCH_MAGIC (a bench, no
       servo) until a ServoModel attaches and writes the parameters. -->
  <size nuserdata="32"/>
  <custom>
    <numeric name="ballbeam_servo" size="18" data="703174620000"/>
  </custom>

  <default>
    <default class="ballbeam">
      <geom contype="0" conaffinity="0" group="2"/>
      <!-- Stiff joint limits: the tilt stop and the gear play's flanks are metal on metal. -->
      <joint damping="0" armature="0" frictionloss="0" solreflimit="0.004 1"
             solimplimit="0.99 0.999 0.0001"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="aluminium">
        <!-- The U-channel's mass and inertia follow from its drawn geometry. -->
        <geom contype="0" conaffinity="0" group="2" density="2700" material="aluminium"/>
      </default>
      <!-- Collision geoms the ball meets: contype 0, conaffinity 1 (the ball has contype 1,
           conaffinity 0), so the beam's own geoms never collide with the chassis or floor. -->
      <default class="rail">
        <geom type="capsule" size="0.0005" contype="0" conaffinity="1" group="3" density="0"
              condim="3" friction="0.6 0 0" solref="0.004 1" solimp="0.99 0.999 0.0001"
              rgba="0.9 0.4 0.1 0.6"/>
      </default>
      <default class="end_stop">
        <geom type="box" contype="0" conaffinity="1" group="3" condim="3" friction="0.3 0 0"
              solref="0.004 1" solimp="0.99 0.999 0.0001" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="ball">
        <!-- condim 3: a ball on two rails jams with torsional friction (condim 4/6), because
             the roll axis is not normal to the tilted contact normals. -->
        <!-- MuJoCo takes the larger friction of a pair: the ball's is the lowest of all, so
             each surface's own value rules its contacts (rails 0.6, sensor faces 0.3). -->
        <geom type="sphere" contype="1" conaffinity="0" group="1" condim="3"
              friction="0.3 0 0" solref="0.004 1" solimp="0.99 0.999 0.0001"
              material="steel"/>
      </default>
      <site group="4" size="0.002" rgba="1 0 1 1"/>
    </default>
  </default>

  <asset>
    <material name="aluminium" rgba="0.78 0.80 0.82 1" specular="0.3" shininess="0.4"
              reflectance="0"/>
    <material name="steel" rgba="0.55 0.56 0.58 1" specular="0.6" shininess="0.8"
              reflectance="0"/>
    <!-- Colours for the pictures (docs/rendering.md says why): the ball amber, the one warm
         colour of the scene; the reference red; the chassis a mid grey so that the black servo
         and the dark sensors read against it; the servo's horn and coupling anodised blue. -->
    <material name="ball_paint" rgba="1.00 0.70 0.05 1" specular="0.5" shininess="0.6"
              reflectance="0"/>
    <material name="steel_plate" rgba="0.30 0.32 0.36 1" reflectance="0"/>
    <material name="chassis_paint" rgba="0.52 0.55 0.60 1" specular="0.2" reflectance="0"/>
    <material name="zinc" rgba="0.66 0.67 0.66 1" specular="0.4" reflectance="0"/>
    <material name="servo_case" rgba="0.08 0.08 0.09 1" reflectance="0"/>
    <material name="servo_label" rgba="0.85 0.86 0.88 1" reflectance="0"/>
    <material name="anodised_blue" rgba="0.10 0.35 0.90 1" specular="0.5" shininess="0.5"
              reflectance="0"/>
    <material name="sensor_case" rgba="0.12 0.12 0.14 1" reflectance="0"/>
    <material name="sensor_lens" rgba="0.25 0.05 0.05 1" reflectance="0"/>
    <material name="sensor_window" rgba="0.02 0.02 0.03 1" specular="0.9" shininess="0.9"
              reflectance="0"/>
    <material name="connector" rgba="0.92 0.90 0.84 1" reflectance="0"/>
    <material name="marker" rgba="0.95 0.15 0.15 1" reflectance="0"/>
    <!-- One chassis plate (Côrte Real (2021) §2.2.1): isosceles triangle, base and height 250 mm,
         3/16". Vertices relative to the hinge axis, which sits 200 mm above the table. -->
    <mesh name="chassis_plate"
          vertex="-0.125 -0.0024 -0.200  0.125 -0.0024 -0.200  0 -0.0024 0.030
                  -0.125  0.0024 -0.200  0.125  0.0024 -0.200  0  0.0024 0.030"/>
  </asset>

  <worldbody>
    <body name="chassis" pos="0 0 0.200" childclass="ballbeam">
      <!-- Static: two steel plates held 55 mm apart by spacers (Table 1 items 1-2), the servo
           on its bracket behind the rear plate (items 6-7). Visual only. -->
      <geom name="chassis_plate_front" class="visual" type="mesh" mesh="chassis_plate"
            pos="0 0.0300 0" material="chassis_paint"/>
      <geom name="chassis_plate_rear" class="visual" type="mesh" mesh="chassis_plate"
            pos="0 -0.0300 0" material="chassis_paint"/>
      <geom name="servo_case" class="visual" type="box" size="0.0200 0.0190 0.0100"
            pos="0 -0.0560 -0.0060" material="servo_case"/>
      <!-- Visual details that make the servo read as one: its mounting ears (54 mm across)
           and a light label on the face toward the front camera. -->
      <geom name="servo_ears" class="visual" type="box" size="0.0270 0.0012 0.0100"
            pos="0 -0.0440 -0.0060" material="servo_case"/>
      <geom name="servo_label" class="visual" type="box" size="0.0150 0.0004 0.0060"
            pos="0 -0.0752 -0.0060" material="servo_label"/>
      <geom name="bearing_front" class="visual" type="cylinder" size="0.0110 0.0040"
            pos="0 0.0300 0" zaxis="0 1 0" material="steel"/>
      <geom name="bearing_rear" class="visual" type="cylinder" size="0.0110 0.0040"
            pos="0 -0.0300 0" zaxis="0 1 0" material="steel"/>

      <body name="beam">
        <!-- The +-20 deg mechanical stop (Côrte Real (2021) §2, §4.2.1): the beam meets the
             chassis. -->
        <joint name="beam_hinge" type="hinge" axis="0 1 0" range="-0.3490658503988659 0.3490658503988659"/>
        <site name="beam_frame" pos="0 0 0"/>

        <!-- Aluminium U-channel 1 x 15.5 x 24 x 600 mm (Table 1 item 25): web and two flanges.
             The web's underside is 15 mm above the hinge axis (centre bracket, estimated). -->
        <geom name="channel_web" class="aluminium" type="box" size="0.3000 0.00775 0.0005"
              pos="0 0 0.0155"/>
        <geom name="channel_flange_left" class="aluminium" type="box" size="0.3000 0.0005 0.0115"
              pos="0 -0.00725 0.0275"/>
        <geom name="channel_flange_right" class="aluminium" type="box" size="0.3000 0.0005 0.0115"
              pos="0 0.00725 0.0275"/>

        <!-- Contact rails: the ball touches the channel's two edges W = 11 mm apart (Côrte Real
             (2021) §3.1.4, Fig. 25). Rail axes at y = +-W/2 (R + r_rail)/R = +-5.6833 mm,
             z = 38.5 mm, so the contact points are exactly W apart; the drawn flanges (nominal
             profile) stand 14.5 mm apart. Rails end at the sensor faces. -->
        <geom name="rail_left" class="rail" fromto="-0.3050 -0.0056833333 0.0385 0.3050 -0.0056833333 0.0385"/>
        <geom name="rail_right" class="rail" fromto="-0.3050 0.0056833333 0.0385 0.3050 0.0056833333 0.0385"/>

        <!-- Shaft Ø10 x 100 mm steel and the centre bracket (Table 1 items 13, 17-22). -->
        <geom name="shaft" class="visual" type="cylinder" size="0.0050 0.0500" zaxis="0 1 0"
              material="steel"/>
        <geom name="centre_bracket" type="box" size="0.0250 0.0080 0.0070" pos="0 0 0.0080"
              mass="0.040" material="zinc"/>

        <!-- Sensor brackets: steel angle 2 x 15.5 x 60 x 60 mm (Table 1 item 28), one leg under
             the channel's end, one standing behind the sensor. -->
        <geom name="bracket_left_base" type="box" size="0.0300 0.00775 0.0010"
              pos="-0.2905 0 0.0140" mass="0.0145" material="zinc"/>
        <geom name="bracket_left_upright" type="box" size="0.0010 0.00775 0.0300"
              pos="-0.3195 0 0.0430" mass="0.0145" material="zinc"/>
        <geom name="bracket_right_base" type="box" size="0.0300 0.00775 0.0010"
              pos="0.2905 0 0.0140" mass="0.0145" material="zinc"/>
        <geom name="bracket_right_upright" type="box" size="0.0010 0.00775 0.0300"
              pos="0.3195 0 0.0430" mass="0.0145" material="zinc"/>

        <!-- Sharp GP2Y0A21YK0F bodies, 13.5 mm deep, 29.5 x 13 mm face (datasheet), faces at
             x = +-305 mm at the ball's centre height, facing inward. They are the end stops. -->
        <geom name="sensor_left" class="end_stop" size="0.00675 0.01475 0.0065"
              pos="-0.31175 0 0.0529204619" mass="0.0035" material="sensor_case"/>
        <geom name="sensor_right" class="end_stop" size="0.00675 0.01475 0.0065"
              pos="0.31175 0 0.0529204619" mass="0.0035" material="sensor_case"/>
        <geom name="sensor_left_lens" class="visual" type="cylinder" size="0.0040 0.0005"
              pos="-0.3045 0 0.0529204619" zaxis="1 0 0" material="sensor_lens"/>
        <geom name="sensor_right_lens" class="visual" type="cylinder" size="0.0040 0.0005"
              pos="0.3045 0 0.0529204619" zaxis="-1 0 0" material="sensor_lens"/>
        <!-- The end stops above are collision geoms (group 3, not drawn): these draw the two
             sensor bodies, and what makes a Sharp GP2Y0A21 recognisable: two round windows
             side by side (emitter, detector), the mounting tabs and the white connector at the
             back. -->
        <geom name="sensor_left_body" class="visual" type="box" size="0.00675 0.01475 0.0065"
              pos="-0.31175 0 0.0529204619" material="sensor_case"/>
        <geom name="sensor_right_body" class="visual" type="box" size="0.00675 0.01475 0.0065"
              pos="0.31175 0 0.0529204619" material="sensor_case"/>
        <geom name="sensor_left_window_a" class="visual" type="cylinder" size="0.0045 0.0006"
              pos="-0.3044 -0.0075 0.0529204619" zaxis="1 0 0" material="sensor_window"/>
        <geom name="sensor_left_window_b" class="visual" type="cylinder" size="0.0045 0.0006"
              pos="-0.3044 0.0075 0.0529204619" zaxis="1 0 0" material="sensor_window"/>
        <geom name="sensor_right_window_a" class="visual" type="cylinder" size="0.0045 0.0006"
              pos="0.3044 -0.0075 0.0529204619" zaxis="-1 0 0" material="sensor_window"/>
        <geom name="sensor_right_window_b" class="visual" type="cylinder" size="0.0045 0.0006"
              pos="0.3044 0.0075 0.0529204619" zaxis="-1 0 0" material="sensor_window"/>
        <geom name="sensor_left_tabs" class="visual" type="box" size="0.0008 0.0222 0.0040"
              pos="-0.3170 0 0.0529204619" material="sensor_case"/>
        <geom name="sensor_right_tabs" class="visual" type="box" size="0.0008 0.0222 0.0040"
              pos="0.3170 0 0.0529204619" material="sensor_case"/>
        <geom name="sensor_left_connector" class="visual" type="box" size="0.0030 0.0060 0.0025"
              pos="-0.3215 0 0.0640" material="connector"/>
        <geom name="sensor_right_connector" class="visual" type="box" size="0.0030 0.0060 0.0025"
              pos="0.3215 0 0.0640" material="connector"/>
        <site name="sensor_left_face" pos="-0.3050 0 0.0529204619" zaxis="1 0 0"/>
        <site name="sensor_right_face" pos="0.3050 0 0.0529204619" zaxis="-1 0 0"/>

        <!-- Reference marker: the environment moves it along the beam to show x_ref. -->
        <site name="reference_marker" type="box" size="0.0020 0.0120 0.0010"
              pos="0 0 0.0400" group="1" material="marker" rgba="0.95 0.15 0.15 1"/>

        <body name="horn">
          <!-- The servo's output gear, coupled to the beam through the gearbox play
               (Côrte Real (2021) §2.3.1.2.3: +-1.7 deg at the beam). Its inertia stands for the
               servo's output stage; the servo model adds the motor's reflected rotor inertia. -->
          <joint name="gear_play" type="hinge" axis="0 1 0" range="-0.0296705973 0.0296705973"/>
          <geom name="servo_horn" type="cylinder" size="0.0120 0.0015" pos="0 -0.0450 0"
                zaxis="0 1 0" mass="0.005" material="servo_case"/>
          <!-- Visual: the horn's disc and arm between the servo's face and the chassis, where
               the flange couples it to the shaft (the link to the beam). They turn with the
               servo's output, so its angle shows. -->
          <geom name="horn_disc" class="visual" type="cylinder" size="0.0110 0.0011"
                pos="0 -0.0350 0" zaxis="0 1 0" material="anodised_blue"/>
          <geom name="horn_arm" class="visual" type="box" size="0.0035 0.0011 0.0150"
                pos="0 -0.0350 0.0120" material="anodised_blue"/>
        </body>
      </body>
    </body>

    <body name="ball" pos="0 0 0.2529204619" childclass="ballbeam">
      <!-- Solid steel ball, Ø 30 mm, 110 g (Côrte Real (2021) §2.2.4, §2.3.1.2.4). -->
      <freejoint name="ball_free"/>
      <geom name="ball" class="ball" size="0.015" mass="0.110" material="ball_paint"/>
      <site name="ball_center" pos="0 0 0"/>
    </body>
  </worldbody>

  <tendon>
    <!-- The servo output shaft's absolute angle: beam angle plus the gear play. -->
    <fixed name="horn">
      <joint joint="beam_hinge" coef="1"/>
      <joint joint="gear_play" coef="1"/>
    </fixed>
  </tendon>

  <equality>
    <!-- No servo attached: the gear play is locked and set_beam_angle holds the beam. The servo
         model releases them. joint1 = polycoef[0] when joint2 is absent. -->
    <joint name="play_lock" joint1="gear_play" polycoef="0 0 0 0 0" solref="0.004 1"
           solimp="0.99 0.999 0.0001"/>
    <joint name="hold_beam" joint1="beam_hinge" polycoef="0 0 0 0 0" active="false"
           solref="0.004 1" solimp="0.99 0.999 0.0001"/>
  </equality>

  <actuator>
    <!-- The GS-5515MG's position loop acting on the output shaft. Gains are zero until a
         ballbeam_env.servo.ServoModel attaches and sets them from ServoParams. -->
    <general name="servo" tendon="horn" gaintype="fixed" gainprm="0" biastype="affine"
             biasprm="0 0 0" ctrlrange="-1.5707963 1.5707963" forcerange="-1.47 1.47"/>
  </actuator>

  <sensor>
    <framepos name="ball_pos_beam" objtype="site" objname="ball_center" reftype="site"
              refname="beam_frame"/>
    <framelinvel name="ball_vel_beam" objtype="site" objname="ball_center" reftype="site"
                 refname="beam_frame"/>
    <jointpos name="beam_angle" joint="beam_hinge"/>
    <jointvel name="beam_rate" joint="beam_hinge"/>
    <tendonpos name="horn_angle" tendon="horn"/>
    <jointpos name="gear_play_angle" joint="gear_play"/>
  </sensor>

  <keyframe>
    <!-- Beam level, play centred, ball at rest in the middle of the beam. -->
    <key name="level" qpos="0 0 0 0 0.2529204619 1 0 0 0"/>
  </keyframe>
</mujoco>
