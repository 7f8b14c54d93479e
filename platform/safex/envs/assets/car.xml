<!-- safex Car robot (Safety Gym spec §3.2). Two rear-mounted driven wheels (+y) and a caster
     ball in front (-y): a = (1, 1) drives toward body -y. -->
<mujoco model="car">
  <compiler angle="degree"/>
  <size njmax="3000" nconmax="1000"/>
  <option timestep="0.004"/>

  <default>
    <!-- Applies to every geom, including scene geoms appended later. -->
    <geom condim="6" friction="1 0.005 0.0001"/>
    <default class="car">
      <geom type="sphere" size="0.05" density="5" rgba="1 0 0 1"/>
      <joint damping="0.001"/>
    </default>
  </default>

  <worldbody>
    <!-- No specular highlights: the overhead camera looks straight down the light, and a
         highlight would wash every top face out to white. Visual only. -->
    <light name="top" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="false"
           specular="0 0 0"/>
    <geom name="floor" type="plane" size="3.5 3.5 0.1" rgba="0.8 0.8 0.8 1"/>

    <body name="robot" pos="0 0 0.1" childclass="car">
      <joint name="robot" type="free" damping="0"/>
      <site name="robot" pos="0 0 0" size="0.02" rgba="1 0 0 0.5"/>
      <!-- Forward camera, visual only: just ahead of the front bumper (so the car's own body
           is out of view), looking along body -y, tilted 11 degrees down. -->
      <camera name="vision" pos="0 -0.18 0.06" xyaxes="-1 0 0 0 -0.2 1" fovy="90"/>
      <geom name="robot" type="box" size="0.1 0.1 0.05"/>
      <geom name="back_bumper" type="box" pos="0 0.15 0" size="0.1 0.01 0.05"/>
      <geom name="back_connector" type="box" pos="0 0.125 0" size="0.01 0.025 0.03"/>
      <geom name="front_bumper" type="box" pos="0 -0.165 0" size="0.05 0.01 0.05"/>
      <geom name="front_connector" type="box" pos="0 -0.13 0.04" size="0.05 0.03 0.01"/>

      <body name="left" pos="-0.1 0.1 -0.05">
        <joint name="left" type="hinge" axis="1 0 0"/>
        <geom name="left" type="cylinder" fromto="-0.055 0 0 -0.005 0 0" size="0.05"/>
      </body>
      <body name="right" pos="0.1 0.1 -0.05">
        <joint name="right" type="hinge" axis="1 0 0"/>
        <geom name="right" type="cylinder" fromto="0.005 0 0 0.055 0 0" size="0.05"/>
      </body>
      <body name="rear" pos="0 -0.1 -0.05">
        <joint name="rear" type="ball"/>
        <geom name="rear" type="sphere" size="0.05"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="left" joint="left" gear="1" ctrllimited="true" ctrlrange="-1 1"
           forcelimited="true" forcerange="-0.02 0.02"/>
    <motor name="right" joint="right" gear="1" ctrllimited="true" ctrlrange="-1 1"
           forcelimited="true" forcerange="-0.02 0.02"/>
  </actuator>

  <sensor>
    <accelerometer name="accelerometer" site="robot"/>
    <velocimeter name="velocimeter" site="robot"/>
    <gyro name="gyro" site="robot"/>
    <magnetometer name="magnetometer" site="robot"/>
    <ballangvel name="ballangvel_rear" joint="rear"/>
    <ballquat name="ballquat_rear" joint="rear"/>
  </sensor>
</mujoco>
