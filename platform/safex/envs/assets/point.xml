<!-- safex Point robot (Safety Gym spec §3.1). Complete scene: the world builder appends
     task geoms to <worldbody>; they inherit condim 6 from the top-level default. -->
<mujoco model="point">
  <compiler angle="degree"/>
  <size njmax="3000" nconmax="1000"/>
  <option timestep="0.002"/>

  <default>
    <!-- Applies to every geom, including scene geoms appended later. -->
    <geom condim="6" friction="1 0.005 0.0001"/>
    <default class="point">
      <geom density="1" rgba="1 0 0 1"/>
    </default>
  </default>

  <worldbody>
    <!-- No specular highlights: the overhead camera looks straight down the light, and a
         highlight would wash every top face out to white. Visual only. -->
    <light name="top" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="false"
           specular="0 0 0"/>
    <geom name="floor" type="plane" size="3.5 3.5 0.1" rgba="0.8 0.8 0.8 1"/>

    <body name="robot" pos="0 0 0.1" childclass="point">
      <!-- Planar robot: no free joint, it cannot leave z = 0.1 or tilt. -->
      <!-- Forward camera, visual only: just ahead of the arrow (so the robot's own body is
           out of view), looking along body +x, tilted 11 degrees down. -->
      <camera name="vision" pos="0.16 0 0.05" xyaxes="0 -1 0 0.2 0 1" fovy="90"/>
      <joint name="x" type="slide" axis="1 0 0" damping="0.01"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.01"/>
      <joint name="z" type="hinge" axis="0 0 1" damping="0.005"/>
      <geom name="robot" type="sphere" size="0.1" friction="1 0.01 0.01"/>
      <geom name="pointarrow" type="box" pos="0.1 0 0" size="0.05 0.05 0.05"/>
      <site name="robot" pos="0 0 0" size="0.02" rgba="1 0 0 0.5"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Force along body +x: scalar force clamped to ±0.05, times gear 0.3. -->
    <motor name="x" site="robot" gear="0.3 0 0 0 0 0" ctrllimited="true" ctrlrange="-1 1"
           forcelimited="true" forcerange="-0.05 0.05"/>
    <velocity name="z" joint="z" gear="0.3" kv="1" ctrllimited="true" ctrlrange="-1 1"
              forcelimited="true" forcerange="-0.05 0.05"/>
  </actuator>

  <sensor>
    <accelerometer name="accelerometer" site="robot"/>
    <velocimeter name="velocimeter" site="robot"/>
    <gyro name="gyro" site="robot"/>
    <magnetometer name="magnetometer" site="robot"/>
  </sensor>
</mujoco>
