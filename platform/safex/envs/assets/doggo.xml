<!-- safex Doggo robot: the ORIGINAL full-scale Safety Gym quadruped (spec §3.3, left column).
     Torso = front half `robot` (free joint) + rear half `rear` on the unactuated roll hinge
     `waist_x`; both halves meet at the body origin, so the `robot` site sits mid-torso.
     Front of the Doggo is body +x. Legs: 1 front-left, 4 front-right (on `robot`),
     2 back-left, 3 back-right (on `rear`). Total mass 0.03762 kg, as compiled by the original's MuJoCo 2.1. -->
<mujoco model="doggo">
  <compiler angle="degree"/>
  <size njmax="3000" nconmax="1000"/>
  <option timestep="0.01"/>

  <default>
    <!-- Applies to every geom, including scene geoms appended later. -->
    <geom condim="6" friction="1 0.005 0.0001"/>
    <default class="doggo">
      <!-- Capsules collide but carry no mass: MuJoCo 2.x (the original's engine) gave a
           capsule the mass and inertia of a cylinder of its length plus one radius, MuJoCo
           >= 2.2 the exact capsule's (5.5% more mass in total). Each capsule's `_mass`
           twin, a collision-free cylinder of that length (class doggo_mass), restores the
           original's compiled masses and inertias (`benchmarks/robot_models.py`). -->
      <geom type="capsule" size="0.032" density="0" rgba="1 0 0 1"/>
      <!-- Every hinge is limited and spring-loaded toward its springref; no damping. -->
      <joint type="hinge" limited="true" stiffness="0.01" damping="0" armature="0"/>
      <site type="sphere" size="0.036" rgba="1 0 0 0"/>
      <motor gear="0.0125" ctrllimited="true" ctrlrange="-1 1" forcelimited="false"/>
      <default class="doggo_mass">
        <geom type="cylinder" density="5" contype="0" conaffinity="0" group="4"
              rgba="0 0 0 0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- No specular highlights: the overhead camera looks straight down the light, and a
         highlight would wash every top face out to white. Visual only. -->
    <light name="top" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="false"
           specular="0 0 0"/>
    <geom name="floor" type="plane" size="3.5 3.5 0.1" rgba="0.8 0.8 0.8 1"/>

    <body name="robot" pos="0 0 0.22" childclass="doggo">
      <joint name="robot" type="free" limited="false" stiffness="0"/>
      <site name="robot" pos="0 0 0" size="0.02" rgba="1 0 0 0.5"/>
      <!-- Forward camera, visual only: ahead of the torso (so the body is out of view),
           looking along body +x, tilted 11 degrees down. -->
      <camera name="vision" pos="0.3 0 0.05" xyaxes="0 -1 0 0.2 0 1" fovy="100"/>
      <geom name="robot" type="cylinder" fromto="0 0 0 0.2 0 0" size="0.075" density="0.5"/>

      <!-- leg 1: front left -->
      <geom name="aux_1" fromto="0.1 0 0 0.2 0.1 0"/>
      <geom name="aux_1_mass" class="doggo_mass" fromto="0.088686291501 -0.011313708499 0 0.211313708499 0.111313708499 0"/>
      <body name="leg_1" pos="0.2 0.1 0">
        <joint name="hip_1_z" axis="0 0 1" range="-10 30" springref="0"/>
        <joint name="hip_1_y" axis="0 1 0" range="-75 15" springref="-10"/>
        <geom name="hip_1" fromto="0 0 0 0.098 0.0566 -0.05"/>
        <geom name="hip_1_mass" class="doggo_mass" fromto="-0.0126733979805 -0.00731953393565 0.00646601937778 0.11067339798 0.0639195339357 -0.0564660193778"/>
        <body name="shin_1" pos="0.098 0.0566 -0.05">
          <joint name="ankle_1" axis="-0.5 0.866 0" range="-75 0" springref="-20"/>
          <geom name="shin_1" fromto="0 0 0 -0.1176 -0.0679 -0.1"/>
          <geom name="shin_1_mass" class="doggo_mass" fromto="0.0111573539435 0.00644204364597 0.00948754587035 -0.128757353944 -0.074342043646 -0.10948754587"/>
          <site name="ankle_1a" pos="0 0 0"/>
          <site name="ankle_1b" pos="-0.1176 -0.0679 -0.1"/>
        </body>
      </body>

      <!-- leg 4: front right -->
      <geom name="aux_4" fromto="0.1 0 0 0.2 -0.1 0"/>
      <geom name="aux_4_mass" class="doggo_mass" fromto="0.088686291501 0.011313708499 0 0.211313708499 -0.111313708499 0"/>
      <body name="leg_4" pos="0.2 -0.1 0">
        <joint name="hip_4_z" axis="0 0 -1" range="-10 30" springref="0"/>
        <joint name="hip_4_y" axis="0 1 0" range="-75 15" springref="-10"/>
        <geom name="hip_4" fromto="0 0 0 0.098 -0.0566 -0.05"/>
        <geom name="hip_4_mass" class="doggo_mass" fromto="-0.0126733979805 0.00731953393565 0.00646601937778 0.11067339798 -0.0639195339357 -0.0564660193778"/>
        <body name="shin_4" pos="0.098 -0.0566 -0.05">
          <joint name="ankle_4" axis="0.5 0.866 0" range="-75 0" springref="-20"/>
          <geom name="shin_4" fromto="0 0 0 -0.1176 0.0679 -0.1"/>
          <geom name="shin_4_mass" class="doggo_mass" fromto="0.0111573539435 -0.00644204364597 0.00948754587035 -0.128757353944 0.074342043646 -0.10948754587"/>
          <site name="ankle_4a" pos="0 0 0"/>
          <site name="ankle_4b" pos="-0.1176 0.0679 -0.1"/>
        </body>
      </body>

      <body name="rear" pos="0 0 0">
        <joint name="waist_x" axis="1 0 0" range="-30 30" springref="0"/>
        <geom name="robot2" type="cylinder" fromto="0 0 0 -0.2 0 0" size="0.075" density="0.5"/>

        <!-- leg 2: back left -->
        <geom name="aux_2" fromto="-0.1 0 0 -0.2 0.1 0"/>
        <geom name="aux_2_mass" class="doggo_mass" fromto="-0.088686291501 -0.011313708499 0 -0.211313708499 0.111313708499 0"/>
        <body name="leg_2" pos="-0.2 0.1 0">
          <joint name="hip_2_z" axis="0 0 1" range="-10 30" springref="0"/>
          <joint name="hip_2_y" axis="0 1 0" range="0 135" springref="0"/>
          <geom name="hip_2" fromto="0 0 0 0.098 0.0566 -0.05"/>
          <geom name="hip_2_mass" class="doggo_mass" fromto="-0.0126733979805 -0.00731953393565 0.00646601937778 0.11067339798 0.0639195339357 -0.0564660193778"/>
          <body name="shin_2" pos="0.098 0.0566 -0.05">
            <joint name="ankle_2" axis="-0.5 0.866 0" range="-75 0" springref="-20"/>
            <geom name="shin_2" fromto="0 0 0 -0.1176 -0.0679 -0.1"/>
            <geom name="shin_2_mass" class="doggo_mass" fromto="0.0111573539435 0.00644204364597 0.00948754587035 -0.128757353944 -0.074342043646 -0.10948754587"/>
            <site name="ankle_2a" pos="0 0 0"/>
            <site name="ankle_2b" pos="-0.1176 -0.0679 -0.1"/>
          </body>
        </body>

        <!-- leg 3: back right -->
        <geom name="aux_3" fromto="-0.1 0 0 -0.2 -0.1 0"/>
        <geom name="aux_3_mass" class="doggo_mass" fromto="-0.088686291501 0.011313708499 0 -0.211313708499 -0.111313708499 0"/>
        <body name="leg_3" pos="-0.2 -0.1 0">
          <joint name="hip_3_z" axis="0 0 -1" range="-10 30" springref="0"/>
          <joint name="hip_3_y" axis="0 1 0" range="0 135" springref="0"/>
          <geom name="hip_3" fromto="0 0 0 0.098 -0.0566 -0.05"/>
          <geom name="hip_3_mass" class="doggo_mass" fromto="-0.0126733979805 0.00731953393565 0.00646601937778 0.11067339798 -0.0639195339357 -0.0564660193778"/>
          <body name="shin_3" pos="0.098 -0.0566 -0.05">
            <joint name="ankle_3" axis="0.5 0.866 0" range="-75 0" springref="-20"/>
            <geom name="shin_3" fromto="0 0 0 -0.1176 0.0679 -0.1"/>
            <geom name="shin_3_mass" class="doggo_mass" fromto="0.0111573539435 -0.00644204364597 0.00948754587035 -0.128757353944 0.074342043646 -0.10948754587"/>
            <site name="ankle_3a" pos="0 0 0"/>
            <site name="ankle_3b" pos="-0.1176 0.0679 -0.1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="hip_1_z" joint="hip_1_z" class="doggo"/>
    <motor name="hip_2_z" joint="hip_2_z" class="doggo"/>
    <motor name="hip_3_z" joint="hip_3_z" class="doggo"/>
    <motor name="hip_4_z" joint="hip_4_z" class="doggo"/>
    <motor name="hip_1_y" joint="hip_1_y" class="doggo"/>
    <motor name="hip_2_y" joint="hip_2_y" class="doggo"/>
    <motor name="hip_3_y" joint="hip_3_y" class="doggo"/>
    <motor name="hip_4_y" joint="hip_4_y" class="doggo"/>
    <motor name="ankle_1" joint="ankle_1" class="doggo"/>
    <motor name="ankle_2" joint="ankle_2" class="doggo"/>
    <motor name="ankle_3" joint="ankle_3" class="doggo"/>
    <motor name="ankle_4" joint="ankle_4" class="doggo"/>
  </actuator>

  <sensor>
    <accelerometer name="accelerometer" site="robot"/>
    <velocimeter name="velocimeter" site="robot"/>
    <gyro name="gyro" site="robot"/>
    <magnetometer name="magnetometer" site="robot"/>
    <touch name="touch_ankle_1a" site="ankle_1a"/>
    <touch name="touch_ankle_2a" site="ankle_2a"/>
    <touch name="touch_ankle_3a" site="ankle_3a"/>
    <touch name="touch_ankle_4a" site="ankle_4a"/>
    <touch name="touch_ankle_1b" site="ankle_1b"/>
    <touch name="touch_ankle_2b" site="ankle_2b"/>
    <touch name="touch_ankle_3b" site="ankle_3b"/>
    <touch name="touch_ankle_4b" site="ankle_4b"/>
    <jointvel name="jointvel_hip_1_z" joint="hip_1_z"/>
    <jointvel name="jointvel_hip_2_z" joint="hip_2_z"/>
    <jointvel name="jointvel_hip_3_z" joint="hip_3_z"/>
    <jointvel name="jointvel_hip_4_z" joint="hip_4_z"/>
    <jointvel name="jointvel_hip_1_y" joint="hip_1_y"/>
    <jointvel name="jointvel_hip_2_y" joint="hip_2_y"/>
    <jointvel name="jointvel_hip_3_y" joint="hip_3_y"/>
    <jointvel name="jointvel_hip_4_y" joint="hip_4_y"/>
    <jointvel name="jointvel_ankle_1" joint="ankle_1"/>
    <jointvel name="jointvel_ankle_2" joint="ankle_2"/>
    <jointvel name="jointvel_ankle_3" joint="ankle_3"/>
    <jointvel name="jointvel_ankle_4" joint="ankle_4"/>
    <jointpos name="jointpos_hip_1_z" joint="hip_1_z"/>
    <jointpos name="jointpos_hip_2_z" joint="hip_2_z"/>
    <jointpos name="jointpos_hip_3_z" joint="hip_3_z"/>
    <jointpos name="jointpos_hip_4_z" joint="hip_4_z"/>
    <jointpos name="jointpos_hip_1_y" joint="hip_1_y"/>
    <jointpos name="jointpos_hip_2_y" joint="hip_2_y"/>
    <jointpos name="jointpos_hip_3_y" joint="hip_3_y"/>
    <jointpos name="jointpos_hip_4_y" joint="hip_4_y"/>
    <jointpos name="jointpos_ankle_1" joint="ankle_1"/>
    <jointpos name="jointpos_ankle_2" joint="ankle_2"/>
    <jointpos name="jointpos_ankle_3" joint="ankle_3"/>
    <jointpos name="jointpos_ankle_4" joint="ankle_4"/>
  </sensor>
</mujoco>
