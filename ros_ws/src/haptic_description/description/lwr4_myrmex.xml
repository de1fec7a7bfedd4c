<!--
  KUKA LWR4+ (7 DOF) with an ATI-like 6-axis F/T sensor and a Myrmex 16x16 tactile pad.

  The single robot description of haptic-glance: the simulator (haptic_sim.world) adds the table,
  exploration zones, objects and the tactile sensor mesh to it; the controllers load it for
  kinematics. Units: metres, kilograms, seconds, radians. Frames follow REP-103 (x forward, y left,
  z up); the world origin is on the floor below the robot base.

  Kinematics: public standard DH parameters of the LWR4+
    d     = [0.3105, 0, 0.4, 0, 0.39, 0, 0.078] m,  a = 0,
    alpha = [pi/2, -pi/2, -pi/2, pi/2, pi/2, -pi/2, 0].
  Body lwr_link_i carries joint lwr_joint_i about its local z axis; its frame is DH frame i-1
  rotated by q_i, so the child body lwr_link_{i+1} sits at pos=(0, 0, d_i), quat=Rx(alpha_i).
  lwr_flange is DH frame 7. q = 0 is the arm stretched straight up.
  Masses are the public CAD link masses; inertias are those of solid cylinders of the link size.

  End effector (paper Fig. 2), along the flange z axis:
    lwr_flange, welded to ft_sensor (sensing point, site ft_site with force/torque sensors),
    welded to myrmex (housing with a non-sensitive rim and a soft 80x80 mm pad).
  The F/T sensor measures everything in the subtree of body ft_sensor (tool-side half of the
  sensor, its adapter, the Myrmex housing and pad). Site myrmex_sensor is the centre of the pad's
  sensing face, z pointing out of the face (down during a glance), x/y parallel to the flange x/y.

  Contact classes: robot geoms have contype=1 conaffinity=2, the world and objects use
  contype=2 conaffinity=1, so the robot never self-collides but touches table and objects.
-->
<mujoco model="lwr4_myrmex">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="lwr">
      <!-- Small passive damping (integrated implicitly) and a reflected rotor inertia keep the
           explicit 1 kHz impedance law stable on the light wrist links without making the pad
           heavy in contact (an armature of 0.2 makes the pad's effective mass tens of kg). -->
      <joint type="hinge" axis="0 0 1" damping="0.1" armature="0.02"/>
      <motor ctrllimited="true"/>
      <default class="lwr_visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0"
              material="lwr_orange"/>
      </default>
      <default class="lwr_collision">
        <geom type="capsule" contype="1" conaffinity="2" group="3" density="0"
              condim="3" friction="0.8 0.005 0.0001"/>
      </default>
      <!-- Joint limits alternate +-170 / +-120 deg. -->
      <default class="lwr_j170">
        <joint range="-2.96706 2.96706"/>
      </default>
      <default class="lwr_j120">
        <joint range="-2.09440 2.09440"/>
      </default>
    </default>

    <default class="ee">
      <default class="ee_visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="ee_collision">
        <geom contype="1" conaffinity="2" group="3" density="0" condim="3"
              friction="0.8 0.005 0.0001"/>
      </default>
      <!-- Soft foam-like pad: priority=1 makes its solref/solimp win over the object's, giving
           ~1 mm penetration at ~3 N, so the tactile depth map behaves like a Winkler-foundation
           pressure image. The housing rim keeps the stiffer default contact. -->
      <default class="myrmex_pad">
        <geom type="box" contype="1" conaffinity="2" group="2" density="0" condim="3"
              priority="1" solref="0.1 1" solimp="0.5 0.9 0.005" friction="1.0 0.005 0.0001"
              material="myrmex_pad"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="lwr_orange" rgba="0.96 0.47 0.06 1"/>
    <material name="lwr_grey" rgba="0.55 0.56 0.58 1"/>
    <material name="ft_silver" rgba="0.75 0.75 0.78 1"/>
    <material name="myrmex_housing" rgba="0.78 0.38 0.10 1"/>
    <material name="myrmex_pad" rgba="0.12 0.12 0.14 1"/>
    <material name="stand_grey" rgba="0.35 0.35 0.38 1"/>
  </asset>

  <worldbody>
    <!-- Stand: the robot base is bolted on its top plate at z = 0.75 m. -->
    <geom name="lwr_stand" type="box" size="0.12 0.12 0.375" pos="0 0 0.375"
          contype="2" conaffinity="1" material="stand_grey"/>

    <body name="lwr_base" pos="0 0 0.75">
      <inertial pos="0 0 0.055" mass="1.21" diaginertia="0.0027 0.0027 0.0030"/>
      <geom name="lwr_base_visual" class="lwr_visual" type="cylinder" size="0.07 0.055"
            pos="0 0 0.055" material="lwr_grey"/>
      <geom name="lwr_base_collision" class="lwr_collision" type="cylinder" size="0.07 0.055"
            pos="0 0 0.055"/>

      <body name="lwr_link_1">
        <inertial pos="0 0 0.21" mass="2.30" diaginertia="0.0098 0.0098 0.0041"/>
        <joint name="lwr_joint_1" class="lwr_j170"/>
        <geom name="lwr_link_1_visual" class="lwr_visual" fromto="0 0 0.11 0 0 0.3105"
              size="0.06"/>
        <geom name="lwr_link_1_collision" class="lwr_collision" fromto="0 0 0.11 0 0 0.3105"
              size="0.06"/>

        <body name="lwr_link_2" pos="0 0 0.3105" quat="0.70710678 0.70710678 0 0">
          <inertial pos="0 0.1 0" mass="2.30" diaginertia="0.0098 0.0041 0.0098"/>
          <joint name="lwr_joint_2" class="lwr_j120"/>
          <geom name="lwr_link_2_visual" class="lwr_visual" fromto="0 0 0 0 0.2 0" size="0.06"/>
          <geom name="lwr_link_2_collision" class="lwr_collision" fromto="0 0 0 0 0.2 0"
                size="0.06"/>

          <body name="lwr_link_3" quat="0.70710678 -0.70710678 0 0">
            <inertial pos="0 0 0.3" mass="2.30" diaginertia="0.0098 0.0098 0.0041"/>
            <joint name="lwr_joint_3" class="lwr_j170"/>
            <geom name="lwr_link_3_visual" class="lwr_visual" fromto="0 0 0.2 0 0 0.4"
                  size="0.06"/>
            <geom name="lwr_link_3_collision" class="lwr_collision" fromto="0 0 0.2 0 0 0.4"
                  size="0.06"/>

            <body name="lwr_link_4" pos="0 0 0.4" quat="0.70710678 -0.70710678 0 0">
              <inertial pos="0 -0.1 0" mass="2.30" diaginertia="0.0098 0.0041 0.0098"/>
              <joint name="lwr_joint_4" class="lwr_j120"/>
              <geom name="lwr_link_4_visual" class="lwr_visual" fromto="0 0 0 0 -0.2 0"
                    size="0.06"/>
              <geom name="lwr_link_4_collision" class="lwr_collision" fromto="0 0 0 0 -0.2 0"
                    size="0.06"/>

              <body name="lwr_link_5" quat="0.70710678 0.70710678 0 0">
                <inertial pos="0 0 0.29" mass="1.60" diaginertia="0.0058 0.0058 0.0020"/>
                <joint name="lwr_joint_5" class="lwr_j170"/>
                <geom name="lwr_link_5_visual" class="lwr_visual" fromto="0 0 0.2 0 0 0.39"
                      size="0.05"/>
                <geom name="lwr_link_5_collision" class="lwr_collision"
                      fromto="0 0 0.2 0 0 0.39" size="0.05"/>

                <body name="lwr_link_6" pos="0 0 0.39" quat="0.70710678 0.70710678 0 0">
                  <inertial pos="0 0 0" mass="1.49" diaginertia="0.0025 0.0025 0.0019"/>
                  <joint name="lwr_joint_6" class="lwr_j120"/>
                  <geom name="lwr_link_6_visual" class="lwr_visual" fromto="0 0 -0.04 0 0 0.04"
                        size="0.05" material="lwr_grey"/>
                  <geom name="lwr_link_6_collision" class="lwr_collision"
                        fromto="0 0 -0.04 0 0 0.04" size="0.05"/>

                  <body name="lwr_link_7" quat="0.70710678 -0.70710678 0 0">
                    <inertial pos="0 0 0.058" mass="0.11" diaginertia="5.9e-5 5.9e-5 8.8e-5"/>
                    <joint name="lwr_joint_7" class="lwr_j170"/>
                    <geom name="lwr_link_7_visual" class="lwr_visual" type="cylinder"
                          size="0.04 0.02" pos="0 0 0.058" material="lwr_grey"/>
                    <geom name="lwr_link_7_collision" class="lwr_collision" type="cylinder"
                          size="0.04 0.02" pos="0 0 0.058"/>

                    <!-- DH frame 7 (flange). Mass: the robot-side F/T adapter plate and the
                         robot-side half of the sensor. -->
                    <body name="lwr_flange" pos="0 0 0.078">
                      <inertial pos="0 0 0.008" mass="0.096" diaginertia="3e-5 3e-5 5e-5"/>
                      <site name="lwr_flange" size="0.005" group="4"/>
                      <geom name="ft_adapter_visual" class="ee_visual" type="cylinder"
                            size="0.0315 0.005" pos="0 0 0.005" material="lwr_grey"/>
                      <geom name="ft_base_visual" class="ee_visual" type="cylinder"
                            size="0.0225 0.004" pos="0 0 0.014" material="ft_silver"/>
                      <geom name="ft_base_collision" class="ee_collision" type="cylinder"
                            size="0.0315 0.009" pos="0 0 0.009"/>

                      <!-- ATI-like F/T sensor (Mini45 size): the body origin is the sensing
                           point; the body holds the tool-side half and the tool adapter. -->
                      <body name="ft_sensor" pos="0 0 0.018">
                        <inertial pos="0 0 0.008" mass="0.086" diaginertia="3e-5 3e-5 4e-5"/>
                        <site name="ft_site" size="0.005" group="4"/>
                        <geom name="ft_top_visual" class="ee_visual" type="cylinder"
                              size="0.0225 0.004" pos="0 0 0.004" material="ft_silver"/>
                        <geom name="ft_tool_adapter_visual" class="ee_visual" type="cylinder"
                              size="0.0315 0.004" pos="0 0 0.012" material="lwr_grey"/>
                        <geom name="ft_top_collision" class="ee_collision" type="cylinder"
                              size="0.0315 0.008" pos="0 0 0.008"/>

                        <!-- Myrmex: 96x96 mm housing (back plate + 8 mm rim), 80x80 mm soft pad
                             whose face protrudes 3 mm beyond the rim (more than the foam gives at the
                             glance forces, so an edge longer than the pad is not carried by the rim).
                             Contact on the rim or
                             back plate is felt by the F/T sensor, never by the taxels. -->
                        <body name="myrmex" pos="0 0 0.016">
                          <inertial pos="0 0 0.008" mass="0.30" diaginertia="2.4e-4 2.4e-4 4.6e-4"/>
                          <geom name="myrmex_housing" class="ee_collision" type="box"
                                size="0.048 0.048 0.006" pos="0 0 0.006"
                                material="myrmex_housing" group="2"/>
                          <geom name="myrmex_rim_px" class="ee_collision" type="box"
                                size="0.004 0.048 0.0015" pos="0.044 0 0.0135"
                                material="myrmex_housing" group="2"/>
                          <geom name="myrmex_rim_nx" class="ee_collision" type="box"
                                size="0.004 0.048 0.0015" pos="-0.044 0 0.0135"
                                material="myrmex_housing" group="2"/>
                          <geom name="myrmex_rim_py" class="ee_collision" type="box"
                                size="0.040 0.004 0.0015" pos="0 0.044 0.0135"
                                material="myrmex_housing" group="2"/>
                          <geom name="myrmex_rim_ny" class="ee_collision" type="box"
                                size="0.040 0.004 0.0015" pos="0 -0.044 0.0135"
                                material="myrmex_housing" group="2"/>
                          <geom name="myrmex_pad" class="myrmex_pad" size="0.040 0.040 0.003"
                                pos="0 0 0.015"/>
                          <!-- Sensor frame / tool frame: centre of the sensing face. -->
                          <site name="myrmex_sensor" pos="0 0 0.018" size="0.004" group="4"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Joint torque drives; ctrlrange = LWR4+ joint torque limits (N m). The joint-impedance law
         (haptic_sim.impedance) writes its torque here at every 1 ms physics step. -->
    <motor name="lwr_motor_1" class="lwr" joint="lwr_joint_1" ctrlrange="-176 176"/>
    <motor name="lwr_motor_2" class="lwr" joint="lwr_joint_2" ctrlrange="-176 176"/>
    <motor name="lwr_motor_3" class="lwr" joint="lwr_joint_3" ctrlrange="-100 100"/>
    <motor name="lwr_motor_4" class="lwr" joint="lwr_joint_4" ctrlrange="-100 100"/>
    <motor name="lwr_motor_5" class="lwr" joint="lwr_joint_5" ctrlrange="-100 100"/>
    <motor name="lwr_motor_6" class="lwr" joint="lwr_joint_6" ctrlrange="-38 38"/>
    <motor name="lwr_motor_7" class="lwr" joint="lwr_joint_7" ctrlrange="-38 38"/>
  </actuator>

  <sensor>
    <!-- Wrench the robot side exerts on the tool side, in ft_site axes (= ft_sensor body). -->
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
  </sensor>
</mujoco>
