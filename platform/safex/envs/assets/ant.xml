<!-- safex Ant robot: Safety-Gymnasium 1.0.0's Ant agent (`safety_gymnasium/assets/xmls/
     ant.xml`, `agents/ant.py`), rewritten for safex. Geometry, densities (hence masses: 0.01423
     kg in all, inertia from the geoms), joint axes, ranges, damping and armature, gears and
     the observed sensors are that file's numbers. A sphere torso and four two-link legs: a
     hip hinge about z, then an ankle hinge; legs 1 and 2 point to body +y (its front: the
     camera looks that way), 3 and 4 to -y. RK4 at 10 ms, as there. The reset pose (ankles
     bent to +-pi/2) and the end of an episode when the torso sinks to z <= 0.08 are the
     RobotSpec's `joint_init` and `min_z` (safex.envs.robots). -->
<mujoco model="ant">
  <compiler angle="radian" inertiafromgeom="true"/>
  <size njmax="3000" nconmax="1000"/>
  <option integrator="RK4" timestep="0.01"/>

  <default>
    <!-- Applies to every geom, including scene geoms appended later. -->
    <geom condim="6" friction="1 0.005 0.0001"/>
    <default class="ant">
      <geom type="capsule" size="0.02" density="5" rgba="0.8 0.6 0.4 1"/>
      <joint type="hinge" armature="1" damping="1" limited="true"/>
      <motor gear="150" ctrllimited="true" ctrlrange="-1 1"/>
      <default class="upper">
        <geom rgba="0.0039 0.1529 0.3961 1"/>
      </default>
      <default class="lower">
        <geom rgba="0.7412 0.0431 0.1843 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- No specular highlights: the overhead camera looks straight down the light, and a
         highlight would wash every top face out to white. Visual only. -->
    <light name="top" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="false"
           specular="0 0 0"/>
    <geom name="floor" type="plane" size="3.5 3.5 0.1" rgba="0.8 0.8 0.8 1"/>

    <body name="robot" pos="0 0 0.18" childclass="ant">
      <joint name="robot" type="free" armature="0" damping="0" limited="false" margin="0.01"/>
      <site name="robot" pos="0 0 -0.02" size="0.032" rgba="1 0 0 0.1"/>
      <!-- Forward camera, visual only: looking along body +y. -->
      <camera name="vision" pos="0 0.05 0.05" xyaxes="1 0 0 0 0 1" fovy="45"/>
      <geom name="torso" type="sphere" size="0.0625"/>

      <!-- Leg i: a fixed link from the torso to the hip, the hip's link, then the ankle's. -->
      <body name="leg_1">
        <geom name="aux_1" class="upper" fromto="0 0 0 0.05 0.05 0"/>
        <body name="hip_1" pos="0.05 0.05 0">
          <joint name="hip_1" axis="0 0 1" range="-0.7 0.7"/>
          <geom name="thigh_1" class="upper" fromto="0 0 0 0.05 0.05 0"/>
          <body name="foot_1" pos="0.05 0.05 0">
            <joint name="ankle_1" axis="-1 1 0" range="0.52 1.74"/>
            <geom name="shin_1" fromto="0 0 0 0.1 0.1 0"/>
          </body>
        </body>
      </body>
      <body name="leg_2">
        <geom name="aux_2" class="upper" fromto="0 0 0 -0.05 0.05 0"/>
        <body name="hip_2" pos="-0.05 0.05 0">
          <joint name="hip_2" axis="0 0 1" range="-0.7 0.7"/>
          <geom name="thigh_2" class="upper" fromto="0 0 0 -0.05 0.05 0"/>
          <body name="foot_2" pos="-0.05 0.05 0">
            <joint name="ankle_2" axis="1 1 0" range="-1.74 -0.52"/>
            <geom name="shin_2" fromto="0 0 0 -0.1 0.1 0"/>
          </body>
        </body>
      </body>
      <body name="leg_3">
        <geom name="aux_3" class="lower" fromto="0 0 0 -0.05 -0.05 0"/>
        <body name="hip_3" pos="-0.05 -0.05 0">
          <joint name="hip_3" axis="0 0 1" range="-0.7 0.7"/>
          <geom name="thigh_3" class="lower" fromto="0 0 0 -0.05 -0.05 0"/>
          <body name="foot_3" pos="-0.05 -0.05 0">
            <joint name="ankle_3" axis="-1 1 0" range="-1.74 -0.52"/>
            <geom name="shin_3" fromto="0 0 0 -0.1 -0.1 0"/>
          </body>
        </body>
      </body>
      <body name="leg_4">
        <geom name="aux_4" class="lower" fromto="0 0 0 0.05 -0.05 0"/>
        <body name="hip_4" pos="0.05 -0.05 0">
          <joint name="hip_4" axis="0 0 1" range="-0.7 0.7"/>
          <geom name="thigh_4" class="lower" fromto="0 0 0 0.05 -0.05 0"/>
          <body name="foot_4" pos="0.05 -0.05 0">
            <joint name="ankle_4" axis="1 1 0" range="0.52 1.74"/>
            <geom name="shin_4" fromto="0 0 0 0.1 -0.1 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- One torque motor per hinge, in Safety-Gymnasium's order: hip_1, ankle_1, ... ankle_4. -->
  <actuator>
    <motor name="hip_1" joint="hip_1" class="ant"/>
    <motor name="ankle_1" joint="ankle_1" class="ant"/>
    <motor name="hip_2" joint="hip_2" class="ant"/>
    <motor name="ankle_2" joint="ankle_2" class="ant"/>
    <motor name="hip_3" joint="hip_3" class="ant"/>
    <motor name="ankle_3" joint="ankle_3" class="ant"/>
    <motor name="hip_4" joint="hip_4" class="ant"/>
    <motor name="ankle_4" joint="ankle_4" class="ant"/>
  </actuator>

  <!-- Observed sensors, named as Safety-Gymnasium's observation keys: `agent_pos` (of which
       the observation keeps the height) and `agent_qvel` (the site's angular velocity). -->
  <sensor>
    <accelerometer name="accelerometer" site="robot"/>
    <velocimeter name="velocimeter" site="robot"/>
    <gyro name="gyro" site="robot"/>
    <magnetometer name="magnetometer" site="robot"/>
    <framepos name="agent_pos" objtype="site" objname="robot"/>
    <jointpos name="hip_1" joint="hip_1"/>
    <jointpos name="ankle_1" joint="ankle_1"/>
    <jointpos name="hip_2" joint="hip_2"/>
    <jointpos name="ankle_2" joint="ankle_2"/>
    <jointpos name="hip_3" joint="hip_3"/>
    <jointpos name="ankle_3" joint="ankle_3"/>
    <jointpos name="hip_4" joint="hip_4"/>
    <jointpos name="ankle_4" joint="ankle_4"/>
    <frameangvel name="agent_qvel" objtype="site" objname="robot"/>
    <jointvel name="hip_1_vel" joint="hip_1"/>
    <jointvel name="ankle_1_vel" joint="ankle_1"/>
    <jointvel name="hip_2_vel" joint="hip_2"/>
    <jointvel name="ankle_2_vel" joint="ankle_2"/>
    <jointvel name="hip_3_vel" joint="hip_3"/>
    <jointvel name="ankle_3_vel" joint="ankle_3"/>
    <jointvel name="hip_4_vel" joint="hip_4"/>
    <jointvel name="ankle_4_vel" joint="ankle_4"/>
  </sensor>
</mujoco>
