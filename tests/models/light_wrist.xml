<!-- Two joints written for the tests: a wrist whose link has 1e-4 kg m^2 (the xArm7 flange's order) with
     0.02 kg m^2 of armature and 1 N m of friction loss, on a 2 ms implicitfast step: the case where the
     Coulomb compensation, fed back on the sensed velocity, breaks the joint loose. Made-up numbers. -->
<mujoco model="light_wrist">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <worldbody>
    <body name="upper" pos="0 0 0.3">
      <inertial mass="2" pos="0.15 0 0" diaginertia="0.002 0.02 0.02"/>
      <joint name="shoulder" axis="0 1 0" armature="0.1" damping="1" frictionloss="1"/>
      <body name="wrist" pos="0.3 0 0">
        <inertial mass="0.1" pos="0 0 0.02" diaginertia="1e-4 1e-4 1e-4"/>
        <joint name="wrist" axis="0 0 1" armature="0.02" damping="0.05" frictionloss="1"/>
        <site name="tool" pos="0.03 0 0.04"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="shoulder" forcerange="-30 30"/>
    <motor joint="wrist" forcerange="-5 5"/>
  </actuator>
</mujoco>
