<!--
  COMAN+-like 28-DoF humanoid for WBC Studio, written from the facts collected in
  shared/robots/comanplus.md (joint offsets, axes, rpy, ranges, efforts and link inertias of the
  public robot description; the right side mirrors the left in y). Assumed by us: the lidar (0.5575 kg)
  and wrist (0.3783 kg) centres and shapes, the palm plate, and all visual shapes.
  Primitive geoms only. Collision: the two sole boxes and the two palm plates; everything else is
  visual (contype = conaffinity = 0, density 0; mass comes from the <inertial> of each body).
  One joint per body; fixed links (DWLExt, Head, Lidar, Wrist, Hand) are bodies without joints.
  Site names are the controller contract: lsole rsole lpalm rpalm lhand rhand lelbow relbow trunk torso head.
  Units: m, kg, kg·m², rad, N·m.
-->
<mujoco model="comanplus">
  <!-- euler = URDF rpy: extrinsic x-y-z = intrinsic z-y-x, written as "yaw pitch roll" -->
  <compiler angle="radian" eulerseq="zyx" autolimits="true"/>
  <!-- design.md §5: 1 kHz, implicitfast, elliptic cones, impratio 20 (within 10..100) -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="20" gravity="0 0 -9.81"/>
  <default>
    <!-- damping 0: the simulator overrides it (Sim(joint_damping=...)) -->
    <joint type="hinge" armature="0.01" damping="0" limited="true"/>
    <motor ctrllimited="true"/>
    <site size="0.01" group="4" rgba="1 0.2 0.2 1"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" density="0" group="1" rgba="0.75 0.75 0.78 1"/>
    </default>
    <default class="contact">
      <!-- robot: contype 2 / conaffinity 1; environment: contype 1 / conaffinity 2 -> robot-environment
           pairs collide, robot-robot pairs do not. Friction 0.5 (MuJoCo uses the larger of the pair). -->
      <geom contype="2" conaffinity="1" density="0" condim="3" friction="0.5 0.005 0.0001" solref="0.002 1" group="2" rgba="0.9 0.5 0.1 1"/>
      <!-- Palm plates use condim 4 with torsional friction 0.1 m: the controller's yaw row for the hand
           (|m_z| <= mu |f_z|, mu = 0.05) lets the QP load the palm with up to 0.05 |f_z| N·m of torsion, and
           the real contact must hold more than the controller assumes (as its sliding friction 0.5 does
           against the assumed 0.05). With condim 3 a 3 x 3 cm plate holds only ~0.01 |f_z| N·m (corner
           friction), creeps about the wall normal and lets the arm's redundant DoF drift (measured: 0.24 rad
           in 2 s of paper-1); at exactly 0.05 it creeps whenever the QP uses the full yaw bound. -->
    </default>
  </default>
  <worldbody>
    <body name="Waist" pos="0 0 0.95">
      <freejoint name="root"/>
      <inertial mass="3.4599" pos="-0.0568 0.00045 -0.03814" fullinertia="0.03813 0.008976 0.039651 9.5e-05 -8.2e-05 9.2e-06"/>
      <geom class="visual" type="box" pos="-0.04 0 -0.04" size="0.07 0.12 0.05"/>
      <site name="trunk" pos="0 0 0"/>
      <body name="LHipMot" pos="0.01545 0.112 -0.05">
        <joint name="LHipLat" axis="1 0 0" range="-0.5236 1.6581"/>
        <inertial mass="2.0936" pos="-0.041436 -0.000241 -0.067438" fullinertia="0.010807 0.011289 0.005392 3.37e-05 -0.001333 5.69e-05"/>
        <geom class="visual" type="capsule" fromto="0 0 0 -0.059 0.07865 -0.1185" size="0.05"/>
        <body name="LThighUpLeg" pos="-0.059 0.07865 -0.1185">
          <joint name="LHipSag" axis="0 1 0" range="-1.9199 1.5533"/>
          <inertial mass="1.6116" pos="0.000587 -0.06244 -0.085057" fullinertia="0.016169 0.014438 0.003925 -2.19e-05 6.01e-05 -0.002717"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 -0.09 -0.25645" size="0.055"/>
          <body name="LThighLowLeg" pos="0 -0.09 -0.25645">
            <joint name="LHipYaw" axis="0 0 1" range="-0.5585 1.5708"/>
            <inertial mass="1.7455" pos="-0.021136 -0.004286 -0.038232" fullinertia="0.005986 0.006648 0.004467 -4e-05 -0.000802 -0.000114"/>
            <geom class="visual" type="capsule" fromto="0 0 0 -0.039 0.0641 -0.0607" size="0.05"/>
            <body name="LLowLeg" pos="-0.039 0.0641 -0.0607">
              <joint name="LKneePitch" axis="0 1 0" range="0 2.4435"/>
              <inertial mass="3.7015" pos="0.027363 -0.057802 -0.193065" fullinertia="0.06467 0.063323 0.008184 0.000369 0.005371 -0.002732"/>
              <geom class="visual" type="capsule" fromto="0 0 0 0.039 -0.0616 -0.425294" size="0.048"/>
              <body name="LFootmot" pos="0.039 -0.0616 -0.425294">
                <joint name="LAnklePitch" axis="0 1 0" range="-0.8727 0.6981"/>
                <inertial mass="0.1772" pos="0.001121 0.000462 0" fullinertia="2.81e-05 9.74e-05 0.0001157 0 0 0"/>
                <body name="LFoot" pos="0 0 0">
                  <joint name="LAnkleRoll" axis="1 0 0" range="-0.2618 0.2618"/>
                  <inertial mass="2.0663" pos="-0.007709 -6.6e-05 -0.043454" fullinertia="0.002693 0.007129 0.008681 4.3e-06 0.00037 -2.6e-06"/>
                  <geom class="visual" type="box" pos="0 0 -0.035" size="0.06 0.045 0.03"/>
                  <geom name="lsole_box" class="contact" type="box" pos="0.00175 0 -0.059" size="0.105 0.055 0.01"/>
                  <site name="lsole" pos="0 0 -0.069"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="RHipMot" pos="0.01545 -0.112 -0.05">
        <joint name="RHipLat" axis="1 0 0" range="-1.6581 0.5236"/>
        <inertial mass="2.0936" pos="-0.041436 0.000241 -0.067438" fullinertia="0.010807 0.011289 0.005392 -3.37e-05 -0.001333 -5.69e-05"/>
        <geom class="visual" type="capsule" fromto="0 0 0 -0.059 -0.07865 -0.1185" size="0.05"/>
        <body name="RThighUpLeg" pos="-0.059 -0.07865 -0.1185">
          <joint name="RHipSag" axis="0 1 0" range="-1.9199 1.5533"/>
          <inertial mass="1.6116" pos="0.000587 0.06244 -0.085057" fullinertia="0.016169 0.014438 0.003925 2.19e-05 6.01e-05 0.002717"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0.09 -0.25645" size="0.055"/>
          <body name="RThighLowLeg" pos="0 0.09 -0.25645">
            <joint name="RHipYaw" axis="0 0 1" range="-1.5708 0.5585"/>
            <inertial mass="1.7455" pos="-0.021136 0.004286 -0.038232" fullinertia="0.005986 0.006648 0.004467 4e-05 -0.000802 0.000114"/>
            <geom class="visual" type="capsule" fromto="0 0 0 -0.039 -0.0641 -0.0607" size="0.05"/>
            <body name="RLowLeg" pos="-0.039 -0.0641 -0.0607">
              <joint name="RKneePitch" axis="0 1 0" range="0 2.4435"/>
              <inertial mass="3.7015" pos="0.027363 0.057802 -0.193065" fullinertia="0.06467 0.063323 0.008184 -0.000369 0.005371 0.002732"/>
              <geom class="visual" type="capsule" fromto="0 0 0 0.039 0.0616 -0.425294" size="0.048"/>
              <body name="RFootmot" pos="0.039 0.0616 -0.425294">
                <joint name="RAnklePitch" axis="0 1 0" range="-0.8727 0.6981"/>
                <inertial mass="0.1772" pos="0.001121 -0.000462 0" fullinertia="2.81e-05 9.74e-05 0.0001157 0 0 0"/>
                <body name="RFoot" pos="0 0 0">
                  <joint name="RAnkleRoll" axis="1 0 0" range="-0.2618 0.2618"/>
                  <inertial mass="2.0663" pos="-0.007709 6.6e-05 -0.043454" fullinertia="0.002693 0.007129 0.008681 -4.3e-06 0.00037 2.6e-06"/>
                  <geom class="visual" type="box" pos="0 0 -0.035" size="0.06 0.045 0.03"/>
                  <geom name="rsole_box" class="contact" type="box" pos="0.00175 0 -0.059" size="0.105 0.055 0.01"/>
                  <site name="rsole" pos="0 0 -0.069"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="DWL" pos="0.012 0 0">
        <joint name="WaistLat" axis="1 0 0" range="-0.5236 0.5236"/>
        <inertial mass="0.7418" pos="0.039413 0.000312 0.005633" fullinertia="0.000944 0.001599 0.001504 4.9e-06 0.000108 -1.1e-05"/>
        <geom class="visual" type="capsule" fromto="0 0 0 -0.0540957 0 0.0635" size="0.045"/>
        <body name="DWLExt" pos="-0.0540957 0 0.0635">
          <inertial mass="0.9691" pos="0 5.2e-05 0.09521" fullinertia="0.003041 0.003047 0.001598 -2.8e-06 9.7e-05 -8.8e-06"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.16815" size="0.05"/>
          <body name="DWYTorso" pos="0 0 0.16815">
            <joint name="WaistYaw" axis="0 0 1" range="-1.7453 1.7453"/>
            <inertial mass="12.5123" pos="-0.059646 0.001431 0.042742" fullinertia="0.210216 0.19983 0.140251 -0.000155 -0.050217 -0.000292"/>
            <geom class="visual" type="box" pos="-0.05 0 0.06" size="0.1 0.15 0.14"/>
            <site name="torso" pos="0 0 0"/>
            <body name="Head" pos="0 0 0.1965">
              <inertial mass="1.2626" pos="0.057449 1.6e-05 0.1303" fullinertia="0.008867 0.011716 0.007902 0 -0.001724 0"/>
              <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.06" size="0.03"/>
              <geom class="visual" type="sphere" pos="0.04 0 0.13" size="0.09"/>
              <site name="head" pos="0 0 0"/>
              <body name="Lidar">
                <inertial mass="0.5575" pos="0.06 0 0.17" fullinertia="0.000576 0.000576 0.000697 0 0 0"/>
                <geom class="visual" type="cylinder" pos="0.06 0 0.17" size="0.05 0.035" rgba="0.2 0.2 0.2 1"/>
              </body>
            </body>
            <body name="LShp" pos="0.0457475 0.169137 0.155126" euler="-0.5235988 0 0.174533">
              <joint name="LShSag" axis="0 1 0" range="-3.352 1.603"/>
              <inertial mass="1.9629" pos="-0.007446 -0.034108 0.00011" fullinertia="0.005355 0.003392 0.006892 -0.000364 1.5e-05 -5.6e-05"/>
              <geom class="visual" type="capsule" fromto="0 0 0 -0.09015 0.062 0" size="0.045"/>
              <body name="LShr" pos="-0.09015 0.062 0" euler="0 0 -0.1745327">
                <joint name="LShLat" axis="1 0 0" range="0 3.517"/>
                <inertial mass="1.8596" pos="0.058142 0 -0.077478" fullinertia="0.013777 0.015677 0.004632 0 0.003769 0"/>
                <geom class="visual" type="capsule" fromto="0 0 0 0.09015 0 -0.21815" size="0.045"/>
                <body name="LShy" pos="0.09015 0 -0.21815">
                  <joint name="LShYaw" axis="0 0 1" range="-2.55 2.55"/>
                  <inertial mass="1.6678" pos="0.014625 -0.000817 -0.028334" fullinertia="0.006448 0.007337 0.003674 0.000156 0.001221 -9e-05"/>
                  <geom class="visual" type="capsule" fromto="0 0 0 0.045 0.05515 -0.074" size="0.04"/>
                  <body name="LElb" pos="0.045 0.05515 -0.074">
                    <joint name="LElbj" axis="0 1 0" range="-2.492 0.298"/>
                    <inertial mass="1.3157" pos="-0.007683 0.040302 -0.043493" fullinertia="0.00433 0.003854 0.001759 0.000117 -0.000419 0.000796"/>
                    <geom class="visual" type="capsule" fromto="0 0 0 -0.015 -0.05515 -0.095" size="0.04"/>
                    <site name="lelbow" pos="0 0 0"/>
                    <body name="LForearm" pos="-0.015 -0.05515 -0.095">
                      <joint name="LForearmPlate" axis="0 0 1" range="-2.55 2.55"/>
                      <inertial mass="1.4909" pos="-0.000111 -0.011591 -0.07816" fullinertia="0.008569 0.007745 0.002744 0 0 0.000329"/>
                      <geom class="visual" type="capsule" fromto="0 0 0 0 0.049 -0.156" size="0.038"/>
                      <body name="LWrMot2" pos="0 0.049 -0.156">
                        <joint name="LWrj1" axis="0 1 0" range="-1.562 1.478"/>
                        <inertial mass="1.1264" pos="0 0.038014 -0.069927" fullinertia="0.005187 0.004804 0.001277 0 0 0.000722"/>
                        <geom class="visual" type="capsule" fromto="0 0 0 0 -0.049 -0.174" size="0.035"/>
                        <body name="LWrMot3" pos="0 -0.049 -0.174">
                          <joint name="LWrj2" axis="0 0 1" range="-2.55 2.55"/>
                          <inertial mass="0.2797" pos="0 0 0.031271" fullinertia="0.000144 0.000144 6.05e-05 0 0 0"/>
                          <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.03" size="0.035"/>
                          <body name="LWrist">
                            <inertial mass="0.3783" pos="0 0 -0.02" fullinertia="0.0001797 0.0001797 0.000303 0 0 0"/>
                            <geom class="visual" type="cylinder" pos="0 0 -0.02" size="0.04 0.015"/>
                          </body>
                          <body name="LHand">
                            <inertial mass="1.4" pos="0.0021 0.0043 -0.0608" fullinertia="0.004634 0.005222 0.001396 0 0 0"/>
                            <geom class="visual" type="box" pos="0 0 -0.1" size="0.045 0.02 0.06"/>
                            <geom name="lpalm_plate" class="contact" condim="4" friction="0.5 0.1 0.0001" type="box" pos="0 -0.025 -0.14" size="0.015 0.005 0.015"/>
                            <site name="lhand" pos="0 -0.025 -0.14"/>
                            <site name="lpalm" pos="0 -0.03 -0.14" xyaxes="1 0 0 0 0 -1"/>
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="RShp" pos="0.0457475 -0.169137 0.155126" euler="0.5235988 0 -0.174533">
              <joint name="RShSag" axis="0 1 0" range="-3.359 1.606"/>
              <inertial mass="1.9629" pos="-0.007446 0.034108 0.00011" fullinertia="0.005355 0.003392 0.006892 0.000364 1.5e-05 5.6e-05"/>
              <geom class="visual" type="capsule" fromto="0 0 0 -0.09015 -0.062 0" size="0.045"/>
              <body name="RShr" pos="-0.09015 -0.062 0" euler="0 0 0.1745327">
                <joint name="RShLat" axis="1 0 0" range="-3.43 0"/>
                <inertial mass="1.8596" pos="0.058142 0 -0.077478" fullinertia="0.013777 0.015677 0.004632 0 0.003769 0"/>
                <geom class="visual" type="capsule" fromto="0 0 0 0.09015 0 -0.21815" size="0.045"/>
                <body name="RShy" pos="0.09015 0 -0.21815">
                  <joint name="RShYaw" axis="0 0 1" range="-2.55 2.55"/>
                  <inertial mass="1.6678" pos="0.014625 0.000817 -0.028334" fullinertia="0.006448 0.007337 0.003674 -0.000156 0.001221 9e-05"/>
                  <geom class="visual" type="capsule" fromto="0 0 0 0.045 -0.05515 -0.074" size="0.04"/>
                  <body name="RElb" pos="0.045 -0.05515 -0.074">
                    <joint name="RElbj" axis="0 1 0" range="-2.488 0.292"/>
                    <inertial mass="1.3157" pos="-0.007683 -0.040302 -0.043493" fullinertia="0.00433 0.003854 0.001759 -0.000117 -0.000419 -0.000796"/>
                    <geom class="visual" type="capsule" fromto="0 0 0 -0.015 0.05515 -0.095" size="0.04"/>
                    <site name="relbow" pos="0 0 0"/>
                    <body name="RForearm" pos="-0.015 0.05515 -0.095">
                      <joint name="RForearmPlate" axis="0 0 1" range="-2.55 2.55"/>
                      <inertial mass="1.4909" pos="-0.000111 0.011591 -0.07816" fullinertia="0.008569 0.007745 0.002744 0 0 -0.000329"/>
                      <geom class="visual" type="capsule" fromto="0 0 0 0 -0.049 -0.156" size="0.038"/>
                      <body name="RWrMot2" pos="0 -0.049 -0.156">
                        <joint name="RWrj1" axis="0 1 0" range="-1.542 1.508"/>
                        <inertial mass="1.1264" pos="0 -0.038014 -0.069927" fullinertia="0.005187 0.004804 0.001277 0 0 -0.000722"/>
                        <geom class="visual" type="capsule" fromto="0 0 0 0 0.049 -0.174" size="0.035"/>
                        <body name="RWrMot3" pos="0 0.049 -0.174">
                          <joint name="RWrj2" axis="0 0 1" range="-2.55 2.55"/>
                          <inertial mass="0.2797" pos="0 0 0.031271" fullinertia="0.000144 0.000144 6.05e-05 0 0 0"/>
                          <geom class="visual" type="capsule" fromto="0 0 0 0 0 -0.03" size="0.035"/>
                          <body name="RWrist">
                            <inertial mass="0.3783" pos="0 0 -0.02" fullinertia="0.0001797 0.0001797 0.000303 0 0 0"/>
                            <geom class="visual" type="cylinder" pos="0 0 -0.02" size="0.04 0.015"/>
                          </body>
                          <body name="RHand">
                            <inertial mass="1.4" pos="0.0021 -0.0043 -0.0608" fullinertia="0.004634 0.005222 0.001396 0 0 0"/>
                            <geom class="visual" type="box" pos="0 0 -0.1" size="0.045 0.02 0.06"/>
                            <geom name="rpalm_plate" class="contact" condim="4" friction="0.5 0.1 0.0001" type="box" pos="0 0.025 -0.14" size="0.015 0.005 0.015"/>
                            <site name="rhand" pos="0 0.025 -0.14"/>
                            <site name="rpalm" pos="0 0.03 -0.14" xyaxes="1 0 0 0 0 1"/>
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
    </body>
  </worldbody>
  <actuator>
    <!-- torque motors, one per joint, in joint order; ctrlrange = ±effort of the description [N·m] -->
    <motor name="LHipLat" joint="LHipLat" ctrlrange="-200 200"/>
    <motor name="LHipSag" joint="LHipSag" ctrlrange="-200 200"/>
    <motor name="LHipYaw" joint="LHipYaw" ctrlrange="-120 120"/>
    <motor name="LKneePitch" joint="LKneePitch" ctrlrange="-200 200"/>
    <motor name="LAnklePitch" joint="LAnklePitch" ctrlrange="-200 200"/>
    <motor name="LAnkleRoll" joint="LAnkleRoll" ctrlrange="-60 60"/>
    <motor name="RHipLat" joint="RHipLat" ctrlrange="-200 200"/>
    <motor name="RHipSag" joint="RHipSag" ctrlrange="-200 200"/>
    <motor name="RHipYaw" joint="RHipYaw" ctrlrange="-120 120"/>
    <motor name="RKneePitch" joint="RKneePitch" ctrlrange="-200 200"/>
    <motor name="RAnklePitch" joint="RAnklePitch" ctrlrange="-200 200"/>
    <motor name="RAnkleRoll" joint="RAnkleRoll" ctrlrange="-60 60"/>
    <motor name="WaistLat" joint="WaistLat" ctrlrange="-140 140"/>
    <motor name="WaistYaw" joint="WaistYaw" ctrlrange="-120 120"/>
    <motor name="LShSag" joint="LShSag" ctrlrange="-140 140"/>
    <motor name="LShLat" joint="LShLat" ctrlrange="-140 140"/>
    <motor name="LShYaw" joint="LShYaw" ctrlrange="-120 120"/>
    <motor name="LElbj" joint="LElbj" ctrlrange="-120 120"/>
    <motor name="LForearmPlate" joint="LForearmPlate" ctrlrange="-35 35"/>
    <motor name="LWrj1" joint="LWrj1" ctrlrange="-35 35"/>
    <motor name="LWrj2" joint="LWrj2" ctrlrange="-20 20"/>
    <motor name="RShSag" joint="RShSag" ctrlrange="-140 140"/>
    <motor name="RShLat" joint="RShLat" ctrlrange="-140 140"/>
    <motor name="RShYaw" joint="RShYaw" ctrlrange="-120 120"/>
    <motor name="RElbj" joint="RElbj" ctrlrange="-120 120"/>
    <motor name="RForearmPlate" joint="RForearmPlate" ctrlrange="-35 35"/>
    <motor name="RWrj1" joint="RWrj1" ctrlrange="-35 35"/>
    <motor name="RWrj2" joint="RWrj2" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
