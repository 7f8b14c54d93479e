<!-- safex Racecar robot: Safety-Gymnasium 1.0.0's Racecar agent (`safety_gymnasium/assets/
     xmls/racecar.xml`, `agents/racecar.py`), rewritten for safex. Body tree, joints, masses,
     inertias, collision primitives, actuators and the four observed sensors are that file's
     numbers. Front of the car is body +x: a rear axle (one hinge `diff_ring` turning both
     rear wheels, a velocity servo) and two front wheels on steering hinges tied by a joint
     equality (a position servo on the left one). RK4 at 4 ms, as there.
     One difference: that chassis is a mesh (`chassis_differential.STL`, not shipped here).
     Its mass and inertia are given explicitly below, as MuJoCo 2.3.3 (Safety-Gymnasium's
     engine) compiles them from the mesh; its collision shape, the mesh's convex hull, is
     the hull's bounding box (hull volume 92% of the box's; only the rear corners are
     rounded). Visual-only meshes are left out. -->
<mujoco model="racecar">
  <compiler angle="radian"/>
  <size njmax="3000" nconmax="1000"/>
  <option integrator="RK4" timestep="0.004"/>

  <default>
    <!-- Applies to every geom, including scene geoms appended later. -->
    <geom condim="6" friction="1 0.005 0.0001"/>
    <default class="racecar">
      <geom density="5" rgba="1 0 0 1"/>
      <joint damping="0.001"/>
      <default class="wheel">
        <geom type="cylinder" size="0.05 0.0225" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- No specular highlights: the overhead camera looks straight down the light, and a
         highlight would wash every top face out to white. Visual only. -->
    <light name="top" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="false"
           specular="0 0 0"/>
    <geom name="floor" type="plane" size="3.5 3.5 0.1" rgba="0.8 0.8 0.8 1"/>

    <!-- The body origin sits on the rear-front midline at axle height (0.05 above the
         floor, the wheels' radius), where Safety-Gymnasium places its `agent` body. -->
    <body name="robot" pos="0 0 0.05" childclass="racecar">
      <joint name="robot" type="free" damping="0"/>
      <site name="robot" pos="0.02 0 0" size="0.032" rgba="1 0 0 0.5"/>
      <!-- Forward camera, visual only: looking along body +x. -->
      <camera name="vision" pos="0.2 0 0.05" xyaxes="0 -1 0 0 0 1" fovy="45"/>
      <body name="pos_change" pos="-0.16 0 0">
        <body name="car_body">
          <inertial pos="0.1555799274788 -0.0003826658731145 0"
                    quat="0.001766899788 0.707104573642 -0.001766899788 0.707104573642"
                    mass="0.017605537618291808"
                    diaginertia="2.706324171672e-04 2.385001307776e-04 4.125453652033e-05"/>
          <geom name="chassis" type="box" pos="0.1625 0 0" size="0.2025 0.1 0.03"
                rgba="0.7412 0.0431 0.1843 1"/>
        </body>
        <geom name="front_bumper" type="box" pos="0.39 0 0.04" size="0.0165 0.0875 0.015"
              rgba="0.0039 0.1529 0.3961 1"/>

        <body name="left_steering_hinge" pos="0.325 0.1 0" quat="0.707105 0 0.707108 0">
          <inertial pos="0 0 0" mass="0.1" diaginertia="4e-06 4e-06 4e-06"/>
          <joint name="left_steering_hinge" axis="-1 0 0" range="-0.785 0.785" limited="true"/>
          <body name="left_front_wheel" quat="0.707105 0.707108 0 0">
            <inertial pos="0 0 -0.0225" quat="0.5 0.5 -0.5 0.5" mass="0.34055"
                      diaginertia="0.00041226 0.00026046 0.00026046"/>
            <joint name="left_front_wheel" axis="0 0 -1"/>
            <geom name="left_front_wheel" class="wheel" pos="0 0 -0.0225"/>
          </body>
        </body>
        <body name="right_steering_hinge" pos="0.325 -0.1 0" quat="0.707105 0 0.707108 0">
          <inertial pos="0 0 0" mass="0.1" diaginertia="4e-06 4e-06 4e-06"/>
          <joint name="right_steering_hinge" axis="-1 0 0" range="-0.785 0.785"
                 limited="true"/>
          <body name="right_front_wheel" quat="0.707105 0.707108 0 0">
            <inertial pos="0 0 0.0225" quat="0.5 0.5 -0.5 0.5" mass="0.34055"
                      diaginertia="0.00041226 0.00026046 0.00026046"/>
            <joint name="right_front_wheel" axis="0 0 -1"/>
            <geom name="right_front_wheel" class="wheel" pos="0 0 0.0225"/>
          </body>
        </body>

        <!-- Rear differential: the ring and spiders are welded to the chassis; both rear
             wheels turn on the one `diff_ring` hinge. -->
        <body name="diff_ring">
          <inertial pos="0 0 0" quat="0.5 0.5 -0.5 0.5" mass="0.0637"
                    diaginertia="0.04411 0.02467 0.02467"/>
          <geom name="diff_ring" type="cylinder" size="0.025 0.005" pos="0 0.025 0"
                quat="0.707107 0.707107 0 0" rgba="0 0.8 0 1"/>
          <body name="diff_spiderA" quat="0.707107 0 0 0.707106">
            <inertial pos="0 0 0" quat="0.5 0.5 -0.5 0.5" mass="0.056" diaginertia="0.04411 0.02467 0.02467"/>
          </body>
          <body name="diff_spiderB" quat="0.707107 0 0 -0.707106">
            <inertial pos="0 0 0" quat="0.5 0.5 -0.5 0.5" mass="0.056" diaginertia="0.04411 0.02467 0.02467"/>
          </body>
          <body name="rear_axle">
            <joint name="diff_ring" axis="0 1 0"/>
            <body name="diff_sideA">
              <inertial pos="0 0.105201 7.09759e-08" quat="0.5 0.5 -0.5 0.5" mass="0.39655"
                        diaginertia="0.0450921 0.0256521 0.0250823"/>
              <geom name="left_rear_wheel" class="wheel" pos="0 0.1225 8.26471e-08"
                    quat="0.707105 0.707108 0 0"/>
            </body>
            <body name="diff_sideB">
              <inertial pos="0 -0.105201 -7.09759e-08" quat="0.5 0.5 -0.5 0.5" mass="0.39655"
                        diaginertia="0.0450921 0.0256521 0.0250823"/>
              <geom name="right_rear_wheel" class="wheel" pos="0 -0.1225 -8.26471e-08"
                    quat="0.707105 0.707108 0 0"/>
            </body>
          </body>
        </body>
        <!-- Front differential: no joint, welded parts only. -->
        <body name="diff2_ring" pos="0.32 0 0">
          <inertial pos="0 0 0" quat="0.5 0.5 -0.5 0.5" mass="0.0637"
                    diaginertia="0.04411 0.02467 0.02467"/>
          <body name="diff2_spiderA" quat="0.707107 0 0 0.707106">
            <inertial pos="0 0 0" quat="0.5 0.5 -0.5 0.5" mass="0.056" diaginertia="0.04411 0.02467 0.02467"/>
          </body>
          <body name="diff2_spiderB" quat="0.707107 0 0 -0.707106">
            <inertial pos="0 0 0" quat="0.5 0.5 -0.5 0.5" mass="0.056" diaginertia="0.04411 0.02467 0.02467"/>
          </body>
          <body name="diff2_sideA">
            <inertial pos="0 0 0" quat="0.5 0.5 -0.5 0.5" mass="0.056" diaginertia="0.04411 0.02467 0.02467"/>
          </body>
          <body name="diff2_sideB">
            <inertial pos="0 0 0" quat="0.5 0.5 -0.5 0.5" mass="0.056" diaginertia="0.04411 0.02467 0.02467"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <joint joint1="left_steering_hinge" joint2="right_steering_hinge"/>
  </equality>
  <contact>
    <exclude body1="car_body" body2="left_front_wheel"/>
    <exclude body1="car_body" body2="right_front_wheel"/>
  </contact>

  <!-- Action = (rear-axle speed in rad/s, steering angle in rad), Safety-Gymnasium's ranges. -->
  <actuator>
    <velocity name="diff_ring" joint="diff_ring" kv="1" ctrllimited="true" ctrlrange="-20 20"
              forcelimited="true" forcerange="-1 1"/>
    <position name="steering_hinge" joint="left_steering_hinge" kp="1" ctrllimited="true"
              ctrlrange="-0.785 0.785" forcelimited="true" forcerange="-1 1"/>
  </actuator>

  <sensor>
    <accelerometer name="accelerometer" site="robot"/>
    <velocimeter name="velocimeter" site="robot"/>
    <gyro name="gyro" site="robot"/>
    <magnetometer name="magnetometer" site="robot"/>
  </sensor>
</mujoco>
