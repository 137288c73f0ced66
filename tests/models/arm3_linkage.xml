<!-- A 3-joint arm written for the tests with a gripper like Menagerie's xarm7.xml: a linkage of hinges that
     branches off the last link into two fingers, closed by connect equalities, driven through a fixed
     tendon. Motor actuators with gear, a joint actuatorfrcrange, no keyframe. Made-up numbers. -->
<mujoco model="arm3_linkage">
  <compiler angle="degree" autolimits="true"/>
  <default>
    <joint damping="0.5" armature="0.05"/>
    <default class="knuckle">
      <joint axis="1 0 0" range="0 50" armature="0.001" damping="0.01"/>
      <geom type="box" size="0.005 0.005 0.02" pos="0 0 0.02" contype="0" conaffinity="0"/>
    </default>
  </default>
  <worldbody>
    <body name="base">
      <geom type="cylinder" size="0.06 0.03" pos="0 0 0.03"/>
      <body name="l1" pos="0 0 0.06">
        <inertial mass="3" pos="0 0 0.1" diaginertia="0.02 0.02 0.008"/>
        <joint name="q1" axis="0 0 1" actuatorfrcrange="-60 60"/>
        <geom type="capsule" size="0.04" fromto="0 0 0.05 0 0 0.2"/>
        <body name="l2" pos="0 0 0.2" euler="90 0 0">
          <inertial mass="2" pos="0.15 0 0" diaginertia="0.002 0.015 0.015"/>
          <joint name="q2" axis="0 0 1" range="-120 120"/>
          <geom type="capsule" size="0.035" fromto="0.05 0 0 0.3 0 0"/>
          <body name="l3" pos="0.3 0 0">
            <inertial mass="1" pos="0.1 0 0" diaginertia="0.001 0.006 0.006"/>
            <joint name="q3" axis="0 0 1" range="-150 150"/>
            <geom type="capsule" size="0.03" fromto="0.05 0 0 0.2 0 0"/>
            <site name="flange" pos="0.2 0 0"/>
            <body name="gripper_base" pos="0.2 0 0" euler="0 90 0">
              <inertial mass="0.3" pos="0 0 0.02" diaginertia="2e-4 2e-4 1e-4"/>
              <body name="left_outer" pos="0 0.02 0.03">
                <inertial mass="0.02" pos="0 0 0.02" diaginertia="1e-6 1e-6 1e-6"/>
                <joint name="left_driver" class="knuckle"/>
                <geom class="knuckle"/>
                <body name="left_finger" pos="0 0 0.04">
                  <inertial mass="0.02" pos="0 0 0.02" diaginertia="1e-6 1e-6 1e-6"/>
                  <joint name="left_tip" class="knuckle" axis="-1 0 0"/>
                  <geom class="knuckle"/>
                  <site name="left_pad" pos="0 -0.01 0.03"/>
                </body>
              </body>
              <body name="left_inner" pos="0 0.01 0.04">
                <inertial mass="0.01" pos="0 0 0.02" diaginertia="1e-6 1e-6 1e-6"/>
                <joint name="left_inner" class="knuckle"/>
                <geom class="knuckle"/>
              </body>
              <body name="right_outer" pos="0 -0.02 0.03" euler="0 0 180">
                <inertial mass="0.02" pos="0 0 0.02" diaginertia="1e-6 1e-6 1e-6"/>
                <joint name="right_driver" class="knuckle"/>
                <geom class="knuckle"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="split">
      <joint joint="left_driver" coef="0.5"/>
      <joint joint="right_driver" coef="0.5"/>
    </fixed>
  </tendon>
  <equality>
    <connect anchor="0 0 0.04" body1="left_inner" body2="left_finger" solref="0.005 1"/>
    <joint joint1="left_driver" joint2="right_driver"/>
  </equality>
  <actuator>
    <motor name="m1" joint="q1"/>
    <motor name="m2" joint="q2" gear="50" forcerange="-1 1"/>
    <motor name="m3" joint="q3" gear="20" forcerange="-1 1"/>
    <general name="grip" tendon="split" ctrlrange="0 255" forcerange="-50 50" gainprm="0.3 0 0" biasprm="0 -100 -10"/>
  </actuator>
</mujoco>
