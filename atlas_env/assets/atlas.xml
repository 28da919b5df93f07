<!--
  Atlas v5 (Boston Dynamics, DRC finals configuration) with 7-DoF arms, in primitive geometry.

  Kinematics (joint origins, axes, ranges), link masses, centres of mass and inertias are those of the
  public v5 robot description (the one shipped with Drake's Atlas example). Effort limits are the v5
  actuator limits and are the actuator force limits here. Geometry is primitive: sole boxes whose
  corners are the controller's contact points, capsules and boxes for shins, thighs, pelvis, torso and
  arms, so that a fall touches the ground.

  This one file is also the controller's model (pinocchio.buildModelFromMJCF), so the simulated robot
  and the controller's model cannot drift apart. The robot is moved by joint torques only: there are no
  position servos, welds, mocap bodies or forces on the pelvis.

  Joint armature stands in for the reflected actuator inertia; it also keeps the light wrist and talus
  links well conditioned at a 1 ms step. Pinocchio reads it into model.armature.
-->
<mujoco model="atlas_v5">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <joint type="hinge" damping="0.1" armature="0.05" limited="true"/>
    <motor ctrllimited="true" forcelimited="true"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" density="0" rgba="0.72 0.74 0.78 1"/>
      <default class="visual_dark">
        <geom rgba="0.22 0.23 0.26 1"/>
      </default>
      <default class="visual_accent">
        <geom rgba="0.85 0.45 0.05 1"/>
      </default>
    </default>
    <!-- Collision geometry touches the floor only (no self-collision). -->
    <default class="collision">
      <geom contype="1" conaffinity="0" group="3" density="0" rgba="0.9 0.2 0.2 0.4" condim="3"/>
      <default class="sole">
        <geom type="box" friction="1.0 0.005 0.0001" solref="0.005 1" priority="1"/>
      </default>
    </default>
    <default class="wrist">
      <joint armature="0.01"/>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.86">
      <freejoint name="floating_base"/>
      <inertial pos="0.0111 0 0.0271" mass="9.509" fullinertia="0.1244 0.0958 0.1167 0.0008 -0.0007 -0.0005"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <geom class="visual_dark" type="box" size="0.09 0.13 0.06" pos="-0.02 0 0.0"/>
      <geom class="collision" type="box" size="0.1 0.15 0.07" pos="-0.02 0 0.0"/>

      <body name="ltorso" pos="-0.0125 0 0">
        <joint name="back_bkz" axis="0 0 1" range="-0.663225 0.663225"/>
        <inertial pos="-0.0112984 -3.15366e-06 0.0746835" mass="2.270"
                  fullinertia="0.0039092 0.00341694 0.00174492 -5.04491e-08 -0.000342157 4.87119e-07"/>
        <geom class="visual_dark" type="cylinder" size="0.05 0.05" pos="0 0 0.09"/>

        <body name="mtorso" pos="0 0 0.162">
          <joint name="back_bky" axis="0 1 0" range="-0.219388 0.538783"/>
          <inertial pos="-0.00816266 -0.0131245 0.0305974" mass="0.799"
                    fullinertia="0.000454181 0.000483282 0.000444215 -6.10764e-05 3.94009e-05 5.27463e-05"/>

          <body name="utorso" pos="0 0 0.05">
            <joint name="back_bkx" axis="1 0 0" range="-0.523599 0.523599"/>
            <inertial pos="-0.0622 0.0023 0.3157" mass="84.409" fullinertia="1.577 1.602 0.565 -0.032 0.102 0.047"/>
            <geom class="visual" type="box" size="0.13 0.17 0.2" pos="-0.05 0 0.3"/>
            <geom class="visual_dark" type="box" size="0.09 0.12 0.07" pos="-0.04 0 0.06"/>
            <geom class="visual_accent" type="box" size="0.06 0.12 0.08" pos="0.1 0 0.36"/>
            <geom class="visual_dark" type="box" size="0.08 0.2 0.06" pos="0.02 0 0.5"/>
            <geom class="collision" type="box" size="0.15 0.2 0.25" pos="-0.04 0 0.3"/>

            <body name="head" pos="0.2546 0 0.6215">
              <joint name="neck_ay" axis="0 1 0" range="-0.602139 1.14319"/>
              <inertial pos="-0.075493 3.3383e-05 0.02774" mass="1.4199"
                        fullinertia="0.0039688 0.0041178 0.0035243 -1.5797e-06 -0.00089293 -6.8415e-07"/>
              <geom class="visual_dark" type="box" size="0.07 0.07 0.07" pos="-0.07 0 0.03"/>
              <geom class="visual_accent" type="cylinder" size="0.025 0.01" pos="0.0 0 0.04" euler="0 1.5708 0"/>
              <geom class="collision" type="sphere" size="0.1" pos="-0.07 0 0.03"/>
            </body>

            <!-- Left arm. As in the public description, its frames are the right arm's turned by pi. -->
            <body name="l_clav" pos="0.1406 0.2256 0.4776" quat="0 0 0 1">
              <joint name="l_arm_shz" axis="0 0 1" range="-1.5708 0.785398"/>
              <inertial pos="0 0 -0.084" mass="4.466" fullinertia="0.011 0.009 0.004 0 0 0.004"/>
              <geom class="visual_dark" type="capsule" size="0.05" fromto="0 0 0  0 -0.11 -0.245"/>
              <body name="l_scap" pos="0 -0.11 -0.245">
                <joint name="l_arm_shx" axis="-1 0 0" range="-1.5708 1.5708"/>
                <inertial pos="0 0 0" mass="3.899" fullinertia="0.00319 0.00583 0.00583 0 0 0"/>
                <geom class="visual" type="capsule" size="0.055" fromto="0 0 0  0 -0.187 -0.016"/>
                <geom class="collision" type="capsule" size="0.055" fromto="0 -0.03 0  0 -0.187 -0.016"/>
                <body name="l_uarm" pos="0 -0.187 -0.016">
                  <joint name="l_arm_ely" axis="0 -1 0" range="0 3.14159"/>
                  <inertial pos="0 0.065 0" mass="4.386" fullinertia="0.00656 0.00358 0.00656 0 0 0"/>
                  <geom class="visual_dark" type="capsule" size="0.05" fromto="0 0 0  0 -0.119 0.0092"/>
                  <body name="l_larm" pos="0 -0.119 0.0092">
                    <joint name="l_arm_elx" axis="-1 0 0" range="0 2.35619"/>
                    <inertial pos="0 0 0" mass="3.248" fullinertia="0.00265 0.00446 0.00446 0 0 0"/>
                    <geom class="visual" type="capsule" size="0.048" fromto="0 0 0  0 -0.29955 -0.00921"/>
                    <geom class="collision" type="capsule" size="0.048" fromto="0 -0.04 0  0 -0.29955 -0.00921"/>
                    <body name="l_ufarm" pos="0 -0.29955 -0.00921" quat="0 0 1 0">
                      <joint name="l_arm_uwy" class="wrist" axis="0 -1 0" range="-3.011 3.011"/>
                      <inertial pos="0.00015 0.08296 0.00037" mass="2.4798" fullinertia="0.012731 0.002857 0.011948 0 0 0"/>
                      <geom class="visual_dark" type="cylinder" size="0.04 0.02" euler="1.5708 0 0"/>
                      <body name="l_lfarm" pos="0 0 0">
                        <joint name="l_arm_mwx" class="wrist" axis="1 0 0" range="-1.7628 1.7628"/>
                        <inertial pos="0.00017 -0.02515 0.00163" mass="0.648" fullinertia="0.000764 0.000429 0.000825 0 0 0"/>
                        <body name="l_hand" pos="0 0 0" quat="0 0 1 0">
                          <joint name="l_arm_lwy" class="wrist" axis="0 -1 0" range="-2.9671 2.9671"/>
                          <inertial pos="0.00016 -0.08159 0.00002" mass="0.5839" fullinertia="0.000388 0.000477 0.000379 0 0 0"/>
                          <geom class="visual_accent" type="box" size="0.04 0.05 0.02" pos="0 -0.09 0"/>
                          <geom class="collision" type="sphere" size="0.05" pos="0 -0.09 0"/>
                          <site name="l_palm" pos="0 -0.1 0" size="0.01"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>

            <!-- Right arm. -->
            <body name="r_clav" pos="0.1406 -0.2256 0.4776">
              <joint name="r_arm_shz" axis="0 0 1" range="-0.785398 1.5708"/>
              <inertial pos="0 0 -0.084" mass="4.466" fullinertia="0.011 0.009 0.004 0 0 0.004"/>
              <geom class="visual_dark" type="capsule" size="0.05" fromto="0 0 0  0 -0.11 -0.245"/>
              <body name="r_scap" pos="0 -0.11 -0.245">
                <joint name="r_arm_shx" axis="1 0 0" range="-1.5708 1.5708"/>
                <inertial pos="0 0 0" mass="3.899" fullinertia="0.00319 0.00583 0.00583 0 0 0"/>
                <geom class="visual" type="capsule" size="0.055" fromto="0 0 0  0 -0.187 -0.016"/>
                <geom class="collision" type="capsule" size="0.055" fromto="0 -0.03 0  0 -0.187 -0.016"/>
                <body name="r_uarm" pos="0 -0.187 -0.016">
                  <joint name="r_arm_ely" axis="0 1 0" range="0 3.14159"/>
                  <inertial pos="0 0.065 0" mass="4.386" fullinertia="0.00656 0.00358 0.00656 0 0 0"/>
                  <geom class="visual_dark" type="capsule" size="0.05" fromto="0 0 0  0 -0.119 0.0092"/>
                  <body name="r_larm" pos="0 -0.119 0.0092">
                    <joint name="r_arm_elx" axis="1 0 0" range="-2.35619 0"/>
                    <inertial pos="0 0 0" mass="3.248" fullinertia="0.00265 0.00446 0.00446 0 0 0"/>
                    <geom class="visual" type="capsule" size="0.048" fromto="0 0 0  0 -0.29955 -0.00921"/>
                    <geom class="collision" type="capsule" size="0.048" fromto="0 -0.04 0  0 -0.29955 -0.00921"/>
                    <body name="r_ufarm" pos="0 -0.29955 -0.00921">
                      <joint name="r_arm_uwy" class="wrist" axis="0 1 0" range="-3.011 3.011"/>
                      <inertial pos="0.00015 0.08296 0.00037" mass="2.4798" fullinertia="0.012731 0.002857 0.011948 0 0 0"/>
                      <geom class="visual_dark" type="cylinder" size="0.04 0.02" euler="1.5708 0 0"/>
                      <body name="r_lfarm" pos="0 0 0">
                        <joint name="r_arm_mwx" class="wrist" axis="1 0 0" range="-1.7628 1.7628"/>
                        <inertial pos="0.00017 -0.02515 0.00163" mass="0.648" fullinertia="0.000764 0.000429 0.000825 0 0 0"/>
                        <body name="r_hand" pos="0 0 0">
                          <joint name="r_arm_lwy" class="wrist" axis="0 1 0" range="-2.9671 2.9671"/>
                          <inertial pos="0.00016 -0.08159 0.00002" mass="0.5839" fullinertia="0.000388 0.000477 0.000379 0 0 0"/>
                          <geom class="visual_accent" type="box" size="0.04 0.05 0.02" pos="0 -0.09 0"/>
                          <geom class="collision" type="sphere" size="0.05" pos="0 -0.09 0"/>
                          <site name="r_palm" pos="0 -0.1 0" size="0.01"/>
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

      <!-- Left leg. -->
      <body name="l_uglut" pos="0 0.089 0">
        <joint name="l_leg_hpz" axis="0 0 1" range="-0.174358 0.786794"/>
        <inertial pos="0.00529262 -0.00344732 0.00313046" mass="1.959"
                  fullinertia="0.00074276 0.000688179 0.00041242 -3.79607e-08 -2.79549e-05 -3.2735e-08"/>
        <body name="l_lglut" pos="0 0 0">
          <joint name="l_leg_hpx" axis="1 0 0" range="-0.523599 0.523599"/>
          <inertial pos="0.0133341 0.0170484 -0.0312052" mass="0.898"
                    fullinertia="0.000691326 0.00126856 0.00106487 -2.24344e-05 2.50508e-06 0.000137862"/>
          <geom class="visual_dark" type="box" size="0.05 0.04 0.05" pos="0.02 0.01 -0.04"/>
          <body name="l_uleg" pos="0.05 0.0225 -0.066">
            <joint name="l_leg_hpy" axis="0 1 0" range="-1.61234 0.65764"/>
            <inertial pos="0 0 -0.21" mass="8.204" fullinertia="0.09 0.09 0.02 0 0 0"/>
            <geom class="visual" type="capsule" size="0.075" fromto="0 0 -0.02  -0.05 0 -0.34"/>
            <geom class="collision" type="capsule" size="0.075" fromto="0 0 -0.02  -0.05 0 -0.34"/>
            <body name="l_lleg" pos="-0.05 0 -0.374">
              <joint name="l_leg_kny" axis="0 1 0" range="0 2.35637"/>
              <inertial pos="0.001 0 -0.187" mass="4.515" fullinertia="0.077 0.076 0.01 0 -0.003 0"/>
              <geom class="visual_dark" type="capsule" size="0.06" fromto="0 0 -0.03  0 0 -0.37"/>
              <geom class="collision" type="capsule" size="0.06" fromto="0 0 -0.03  0 0 -0.37"/>
              <body name="l_talus" pos="0 0 -0.422">
                <joint name="l_leg_aky" axis="0 1 0" range="-1 0.7"/>
                <inertial pos="0 0 0" mass="0.125" fullinertia="1.01674e-05 8.42775e-06 1.30101e-05 0 0 0"/>
                <body name="l_foot" pos="0 0 0">
                  <joint name="l_leg_akx" axis="1 0 0" range="-0.8 0.8"/>
                  <inertial pos="0.027 0 -0.067" mass="2.410" fullinertia="0.002 0.007 0.008 0 0 0"/>
                  <site name="l_ankle_ft" pos="0 0 0" size="0.01"/>
                  <site name="l_sole" pos="0.0426 0.0017 -0.07645" size="0.01"/>
                  <site name="l_contact_toe_out" pos="0.1728 0.066 -0.07645" size="0.005"/>
                  <site name="l_contact_toe_in" pos="0.1728 -0.0626 -0.07645" size="0.005"/>
                  <site name="l_contact_heel_in" pos="-0.0876 -0.0626 -0.07645" size="0.005"/>
                  <site name="l_contact_heel_out" pos="-0.0876 0.066 -0.07645" size="0.005"/>
                  <geom class="visual_dark" type="box" size="0.05 0.05 0.03" pos="0.0 0 -0.03"/>
                  <geom class="visual" type="box" size="0.1302 0.0643 0.015" pos="0.0426 0.0017 -0.06145"/>
                  <geom name="l_sole" class="sole" size="0.1302 0.0643 0.015" pos="0.0426 0.0017 -0.06145"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- Right leg: the left one mirrored in y. -->
      <body name="r_uglut" pos="0 -0.089 0">
        <joint name="r_leg_hpz" axis="0 0 1" range="-0.786794 0.174358"/>
        <inertial pos="0.00529262 0.00344732 0.00313046" mass="1.959"
                  fullinertia="0.00074276 0.000688179 0.00041242 3.79607e-08 -2.79549e-05 3.2735e-08"/>
        <body name="r_lglut" pos="0 0 0">
          <joint name="r_leg_hpx" axis="1 0 0" range="-0.523599 0.523599"/>
          <inertial pos="0.0133341 -0.0170484 -0.0312052" mass="0.898"
                    fullinertia="0.000691326 0.00126856 0.00106487 2.24344e-05 2.50508e-06 -0.000137862"/>
          <geom class="visual_dark" type="box" size="0.05 0.04 0.05" pos="0.02 -0.01 -0.04"/>
          <body name="r_uleg" pos="0.05 -0.0225 -0.066">
            <joint name="r_leg_hpy" axis="0 1 0" range="-1.61234 0.65764"/>
            <inertial pos="0 0 -0.21" mass="8.204" fullinertia="0.09 0.09 0.02 0 0 0"/>
            <geom class="visual" type="capsule" size="0.075" fromto="0 0 -0.02  -0.05 0 -0.34"/>
            <geom class="collision" type="capsule" size="0.075" fromto="0 0 -0.02  -0.05 0 -0.34"/>
            <body name="r_lleg" pos="-0.05 0 -0.374">
              <joint name="r_leg_kny" axis="0 1 0" range="0 2.35637"/>
              <inertial pos="0.001 0 -0.187" mass="4.515" fullinertia="0.077 0.076 0.01 0 -0.003 0"/>
              <geom class="visual_dark" type="capsule" size="0.06" fromto="0 0 -0.03  0 0 -0.37"/>
              <geom class="collision" type="capsule" size="0.06" fromto="0 0 -0.03  0 0 -0.37"/>
              <body name="r_talus" pos="0 0 -0.422">
                <joint name="r_leg_aky" axis="0 1 0" range="-1 0.7"/>
                <inertial pos="0 0 0" mass="0.125" fullinertia="1.01674e-05 8.42775e-06 1.30101e-05 0 0 0"/>
                <body name="r_foot" pos="0 0 0">
                  <joint name="r_leg_akx" axis="1 0 0" range="-0.8 0.8"/>
                  <inertial pos="0.027 0 -0.067" mass="2.41" fullinertia="0.002 0.007 0.008 0 0 0"/>
                  <site name="r_ankle_ft" pos="0 0 0" size="0.01"/>
                  <site name="r_sole" pos="0.0426 -0.0017 -0.07645" size="0.01"/>
                  <site name="r_contact_toe_out" pos="0.1728 -0.066 -0.07645" size="0.005"/>
                  <site name="r_contact_toe_in" pos="0.1728 0.0626 -0.07645" size="0.005"/>
                  <site name="r_contact_heel_in" pos="-0.0876 0.0626 -0.07645" size="0.005"/>
                  <site name="r_contact_heel_out" pos="-0.0876 -0.066 -0.07645" size="0.005"/>
                  <geom class="visual_dark" type="box" size="0.05 0.05 0.03" pos="0.0 0 -0.03"/>
                  <geom class="visual" type="box" size="0.1302 0.0643 0.015" pos="0.0426 -0.0017 -0.06145"/>
                  <geom name="r_sole" class="sole" size="0.1302 0.0643 0.015" pos="0.0426 -0.0017 -0.06145"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="back_bkz" joint="back_bkz" ctrlrange="-106 106" forcerange="-106 106"/>
    <motor name="back_bky" joint="back_bky" ctrlrange="-445 445" forcerange="-445 445"/>
    <motor name="back_bkx" joint="back_bkx" ctrlrange="-300 300" forcerange="-300 300"/>
    <motor name="neck_ay" joint="neck_ay" ctrlrange="-25 25" forcerange="-25 25"/>
    <motor name="l_arm_shz" joint="l_arm_shz" ctrlrange="-87 87" forcerange="-87 87"/>
    <motor name="l_arm_shx" joint="l_arm_shx" ctrlrange="-99 99" forcerange="-99 99"/>
    <motor name="l_arm_ely" joint="l_arm_ely" ctrlrange="-63 63" forcerange="-63 63"/>
    <motor name="l_arm_elx" joint="l_arm_elx" ctrlrange="-112 112" forcerange="-112 112"/>
    <motor name="l_arm_uwy" joint="l_arm_uwy" ctrlrange="-25 25" forcerange="-25 25"/>
    <motor name="l_arm_mwx" joint="l_arm_mwx" ctrlrange="-25 25" forcerange="-25 25"/>
    <motor name="l_arm_lwy" joint="l_arm_lwy" ctrlrange="-25 25" forcerange="-25 25"/>
    <motor name="r_arm_shz" joint="r_arm_shz" ctrlrange="-87 87" forcerange="-87 87"/>
    <motor name="r_arm_shx" joint="r_arm_shx" ctrlrange="-99 99" forcerange="-99 99"/>
    <motor name="r_arm_ely" joint="r_arm_ely" ctrlrange="-63 63" forcerange="-63 63"/>
    <motor name="r_arm_elx" joint="r_arm_elx" ctrlrange="-112 112" forcerange="-112 112"/>
    <motor name="r_arm_uwy" joint="r_arm_uwy" ctrlrange="-25 25" forcerange="-25 25"/>
    <motor name="r_arm_mwx" joint="r_arm_mwx" ctrlrange="-25 25" forcerange="-25 25"/>
    <motor name="r_arm_lwy" joint="r_arm_lwy" ctrlrange="-25 25" forcerange="-25 25"/>
    <motor name="l_leg_hpz" joint="l_leg_hpz" ctrlrange="-275 275" forcerange="-275 275"/>
    <motor name="l_leg_hpx" joint="l_leg_hpx" ctrlrange="-530 530" forcerange="-530 530"/>
    <motor name="l_leg_hpy" joint="l_leg_hpy" ctrlrange="-840 840" forcerange="-840 840"/>
    <motor name="l_leg_kny" joint="l_leg_kny" ctrlrange="-890 890" forcerange="-890 890"/>
    <motor name="l_leg_aky" joint="l_leg_aky" ctrlrange="-740 740" forcerange="-740 740"/>
    <motor name="l_leg_akx" joint="l_leg_akx" ctrlrange="-360 360" forcerange="-360 360"/>
    <motor name="r_leg_hpz" joint="r_leg_hpz" ctrlrange="-275 275" forcerange="-275 275"/>
    <motor name="r_leg_hpx" joint="r_leg_hpx" ctrlrange="-530 530" forcerange="-530 530"/>
    <motor name="r_leg_hpy" joint="r_leg_hpy" ctrlrange="-840 840" forcerange="-840 840"/>
    <motor name="r_leg_kny" joint="r_leg_kny" ctrlrange="-890 890" forcerange="-890 890"/>
    <motor name="r_leg_aky" joint="r_leg_aky" ctrlrange="-740 740" forcerange="-740 740"/>
    <motor name="r_leg_akx" joint="r_leg_akx" ctrlrange="-360 360" forcerange="-360 360"/>
  </actuator>

  <sensor>
    <framequat name="imu_orientation" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accelerometer" site="imu"/>
    <force name="l_ankle_force" site="l_ankle_ft"/>
    <torque name="l_ankle_torque" site="l_ankle_ft"/>
    <force name="r_ankle_force" site="r_ankle_ft"/>
    <torque name="r_ankle_torque" site="r_ankle_ft"/>
  </sensor>
</mujoco>
