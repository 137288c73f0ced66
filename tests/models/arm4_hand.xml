<!-- A 4-joint arm written for the tests in the way MuJoCo Menagerie writes arms: default classes,
     armature, damping and friction loss on the joints, position actuators with forcerange and gear, mesh-free
     collision geoms, a 2 ms implicitfast step, a two-finger hand (slides coupled by an equality, driven
     through a tendon) and a home keyframe. Numbers are made up; no real robot. -->
<mujoco model="arm4_hand">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <default>
    <default class="arm">
      <joint axis="0 0 1" armature="0.1" damping="1.0" frictionloss="0.2"/>
      <position kp="400" kv="40" forcerange="-40 40"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="collision">
        <geom group="3"/>
      </default>
    </default>
    <default class="finger">
      <joint type="slide" axis="0 1 0" range="0 0.04" armature="0.01" damping="10"/>
    </default>
  </default>
  <worldbody>
    <body name="base" childclass="arm">
      <geom class="visual" type="cylinder" size="0.08 0.05" pos="0 0 0.05"/>
      <geom class="collision" type="cylinder" size="0.08 0.05" pos="0 0 0.05"/>
      <body name="shoulder" pos="0 0 0.1">
        <inertial mass="4" pos="0 0 0.1" diaginertia="0.03 0.03 0.01"/>
        <joint name="j1" range="-3 3"/>
        <geom class="collision" type="capsule" size="0.05" fromto="0 0 0.06 0 0 0.2"/>
        <body name="upper" pos="0 0 0.2" quat="0.7071068 0.7071068 0 0">
          <inertial mass="3" pos="0.15 0 0" fullinertia="0.005 0.03 0.03 0.001 0 0"/>
          <joint name="j2" range="-2 2" armature="0.2"/>
          <geom class="collision" type="capsule" size="0.04" fromto="0 0 0 0.3 0 0"/>
          <body name="fore" pos="0.3 0 0">
            <inertial mass="2" pos="0.12 0.01 0" diaginertia="0.002 0.015 0.015"/>
            <joint name="j3" range="-2.5 2.5"/>
            <geom class="collision" type="capsule" size="0.035" fromto="0.05 0 0 0.25 0 0"/>
            <body name="wrist" pos="0.25 0 0" euler="0 1.5707963 0">
              <inertial mass="0.6" pos="0 0 0.03" diaginertia="0.0006 0.0006 0.0004"/>
              <joint name="j4" range="-3 3" armature="0.02" frictionloss="0.05"/>
              <geom class="collision" type="cylinder" size="0.03 0.03" pos="0 0 0.03"/>
              <site name="flange" pos="0 0 0.06"/>
              <body name="hand" pos="0 0 0.06">
                <inertial mass="0.4" pos="0 0 0.02" diaginertia="0.0005 0.0003 0.0005"/>
                <geom class="collision" type="box" size="0.02 0.05 0.01" pos="0 0 0.01"/>
                <site name="tcp" pos="0 0 0.1"/>
                <body name="left_finger" pos="0 0 0.03">
                  <inertial mass="0.02" pos="0 0.01 0.02" diaginertia="2e-6 2e-6 1e-6"/>
                  <joint name="finger_left" class="finger"/>
                  <geom class="visual" type="box" size="0.005 0.005 0.02" pos="0 0.01 0.02"/>
                </body>
                <body name="right_finger" pos="0 0 0.03" quat="0 0 0 1">
                  <inertial mass="0.02" pos="0 0.01 0.02" diaginertia="2e-6 2e-6 1e-6"/>
                  <joint name="finger_right" class="finger"/>
                  <geom class="visual" type="box" size="0.005 0.005 0.02" pos="0 0.01 0.02"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="split">
      <joint joint="finger_left" coef="0.5"/>
      <joint joint="finger_right" coef="0.5"/>
    </fixed>
  </tendon>
  <equality>
    <joint joint1="finger_left" joint2="finger_right" solimp="0.95 0.99 0.001" solref="0.005 1"/>
  </equality>
  <actuator>
    <position class="arm" name="a1" joint="j1" gear="2" forcerange="-50 50" ctrlrange="-3 3"/>
    <position class="arm" name="a2" joint="j2" ctrlrange="-2 2"/>
    <position class="arm" name="a3" joint="j3" forcerange="-20 20" ctrlrange="-2.5 2.5"/>
    <position class="arm" name="a4" joint="j4" forcerange="-5 5" ctrlrange="-3 3"/>
    <general name="hand" tendon="split" ctrlrange="0 255" forcerange="-100 100" gainprm="0.01568627451 0 0"
      biasprm="0 -100 -10"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0 0.6 -1.2 0.3 0.02 0.02" ctrl="0 0.6 -1.2 0.3 255"/>
  </keyframe>
</mujoco>
