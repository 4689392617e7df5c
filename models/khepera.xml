<!--
  Khepera I miniature robot (K-Team), for ens3-mj.

  Units: metres, kilograms, seconds, radians (angles in this file are degrees, see <compiler>).
  Frame: x forward, y left, z up; the body frame sits on the floor under the robot's centre.

  Geometry (reference khepera.md section 1): body 55 mm diameter x 30 mm high, two wheels of
  15 mm diameter on a 52 mm axle, frictionless front and rear support points, 80 g in total.
  The wheels and both supports touch the floor at z = 0 (the chassis clears it by 3 mm; the
  Webots Khepera1 collision cylinder clears it by 2 mm); the reference gives no support
  positions, so they stay at +-20 mm on the centre line. Centre of mass 5 mm above the floor,
  as Webots' Khepera1.proto sets it (motors and batteries sit low). The robot starts at its
  computed rest height (ens3_mj.episode.rest_height), not at z = 0.
  Sensors (section 2.1, Webots Khepera1 poses): 8 IR proximity sites ir0..ir7 at z = 14.5 mm and
  8 ambient-light sites ls0..ls7 at z = 14.4 mm, numbered 0 = left, 1 = front-left, 2/3 = front,
  4 = front-right, 5 = right, 6/7 = rear. Each site's +x axis is the sensor's optical axis.
  The readings themselves are computed by ens3_mj.sensors with mj_ray (MuJoCo has no IR or light
  sensor of this kind).

  Wheel actuators take Khepera speed units directly: ctrl = pulses per 10 ms (max 127).
  One pulse = 1/12 mm of wheel travel, so 1 unit = 100 pulses/s = 8.33 mm/s of rim speed; with a
  7.5 mm wheel radius that is 1.111 rad/s of wheel speed, hence gear = 0.9 (units per rad/s).

  Geom groups: 2 = robot (ray casts for sensing only see group 0, the arena).
  Classes (Menagerie style): `collision` geoms (chassis, wheels, supports) take part in contacts,
  `visual` geoms (top plate, nose) never collide (contype = conaffinity = 0). Both stay in
  group 2 and carry their mass: Menagerie's split into groups 2 and 3 would not change the
  physics, but the geoms, their order and ids are kept exactly as the golden runs were made.
  Colours live in named materials, not in inline rgba.
  Timestep: in an arena the task sets it from robot.physics_timestep, whose one default is in
  tasks/_defaults.yaml; the 0.02 s here serves this file on its own (the viewer, scene.xml),
  where the `home` keyframe's rest height holds only at the runs' timestep (at MuJoCo's 2 ms
  default the contacts settle 0.05 mm higher). tests/test_model.py holds it to the default.
  Keyframe `home`: standing at rest at the origin, z = the rest height that
  ens3_mj.episode.rest_height computes (the contacts sink the robot by 0.07 mm); a run does not
  use it (the start pose is computed), it is there for the viewer and for the tests.
  Integrator: implicitfast, as MuJoCo recommends for velocity servos; wheel armature keeps the
  tiny wheel inertia well conditioned (reference stack.md section 1.5).
-->
<mujoco model="khepera">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.02" integrator="implicitfast"/>

  <asset>
    <material name="chassis" rgba="0.15 0.45 0.15 1"/>
    <material name="top_plate" rgba="0.8 0.8 0.8 1"/>
    <material name="wheel" rgba="0.1 0.1 0.1 1"/>
    <material name="support" rgba="0.7 0.7 0.7 1"/>
    <material name="marker" rgba="0.9 0.1 0.1 1"/>
    <material name="ir" rgba="0.9 0.1 0.1 1"/>
    <material name="ls" rgba="0.95 0.8 0.1 1"/>
    <material name="centre" rgba="0 0 1 1"/>
  </asset>

  <default>
    <default class="khepera">
      <!-- solimp: a stiffer contact impedance than MuJoCo's default (0.9 0.95) keeps the wheels
           from sinking 0.5 mm into the floor at the 20 ms timestep, which would shrink their
           rolling radius by 6 % -->
      <geom group="2" friction="1 0.005 0.0001"
            solimp="0.99 0.999 0.001"/>
      <site group="2" size="0.002" material="ir"/>
      <default class="visual">
        <geom contype="0" conaffinity="0"/>
      </default>
      <default class="collision">
        <geom contype="1" conaffinity="1"/>
        <default class="chassis">
          <!-- 70 g body; the bottom plate clears the floor by 3 mm -->
          <geom type="cylinder" size="0.0275 0.0135" pos="0 0 0.0165" mass="0.070"
                material="chassis"/>
        </default>
        <default class="wheel">
          <!-- 15 mm diameter, 3 mm wide, 5 g. Collision shape: an ellipsoid (semi-axes x, y, z),
               which touches the floor at a single point, so a wheel does not scrub when the
               robot turns on the spot (a flat cylinder makes two contacts across its width) -->
          <geom type="ellipsoid" size="0.0075 0.0015 0.0075" mass="0.005" material="wheel"/>
          <!-- armature in kg m^2: the rotor inertia of the geared motor seen at the wheel; with
               2e-5 a full-speed start takes the wheel to 90 % of its speed in about 4 control
               steps (160 ms) instead of overshooting within one 20 ms physics step (2e-6 did,
               and the reaction pitched the robot 5 degrees onto its chassis rim). The real
               motor's inertia is not in the reference: this value is chosen for that reason.
               damping in N m s/rad -->
          <joint type="hinge" axis="0 1 0" armature="2e-5" damping="0"/>
        </default>
        <default class="support">
          <!-- frictionless support point: condim 1, priority 1 wins over the floor's friction -->
          <geom type="sphere" size="0.003" mass="0.0001" condim="1" priority="1"
                material="support"/>
        </default>
      </default>
      <default class="ir">
        <site type="box" size="0.0015 0.002 0.001" material="ir"/>
      </default>
      <default class="ls">
        <site type="box" size="0.0010 0.0015 0.0008" material="ls"/>
      </default>
      <default class="drive">
        <!-- velocity servo: torque = gear * kv * (ctrl - gear * qvel); kv in N m per speed
             unit; forcerange bounds the servo output (motor torque 0.0045 N m after gear) -->
        <velocity kv="0.0005" gear="0.9" ctrlrange="-127 127" forcerange="-0.005 0.005"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="khepera" childclass="khepera">
      <freejoint name="root"/>
      <!-- mass properties of the body (chassis, batteries, motors, board): 80 g minus the
           wheels, centre of mass 5 mm above the floor as in Webots' Khepera1.proto
           (centerOfMass 0 0 0.005; reference khepera.md section 1.1), because motors and
           batteries sit low; the inertia is that of the 55 x 27 mm cylinder. An explicit
           inertial overrides the geoms' masses of this body. -->
      <inertial pos="0 0 0.005" mass="0.0702" diaginertia="1.75e-5 1.75e-5 2.65e-5"/>
      <geom name="chassis" class="chassis"/>
      <geom name="top_plate" class="visual" type="cylinder" size="0.0265 0.0005"
            pos="0 0 0.0305" mass="0.0005" material="top_plate"/>
      <geom name="support_front" class="support" pos="0.020 0 0.003"/>
      <geom name="support_rear" class="support" pos="-0.020 0 0.003"/>
      <site name="centre" pos="0 0 0.0145" size="0.001" material="centre"/>
      <!-- heading marker so the front is visible in the viewer -->
      <geom name="nose" class="visual" type="box" size="0.004 0.002 0.0005"
            pos="0.020 0 0.031" mass="0.0001" material="marker"/>

      <!-- IR proximity sensors, Webots Khepera1 poses (x, y in mm; heading in degrees) -->
      <site name="ir0" class="ir" pos="0.0120  0.0245 0.0145" euler="0 0 85"/>
      <site name="ir1" class="ir" pos="0.0210  0.0185 0.0145" euler="0 0 45"/>
      <site name="ir2" class="ir" pos="0.0270  0.0075 0.0145" euler="0 0 0"/>
      <site name="ir3" class="ir" pos="0.0270 -0.0075 0.0145" euler="0 0 0"/>
      <site name="ir4" class="ir" pos="0.0210 -0.0185 0.0145" euler="0 0 -45"/>
      <site name="ir5" class="ir" pos="0.0120 -0.0245 0.0145" euler="0 0 -85"/>
      <site name="ir6" class="ir" pos="-0.0260 -0.0090 0.0145" euler="0 0 180"/>
      <site name="ir7" class="ir" pos="-0.0260  0.0090 0.0145" euler="0 0 180"/>

      <!-- ambient light sensors: same device, same place, 0.1 mm lower (Webots ls0..ls7) -->
      <site name="ls0" class="ls" pos="0.0120  0.0245 0.0144" euler="0 0 85"/>
      <site name="ls1" class="ls" pos="0.0210  0.0185 0.0144" euler="0 0 45"/>
      <site name="ls2" class="ls" pos="0.0270  0.0075 0.0144" euler="0 0 0"/>
      <site name="ls3" class="ls" pos="0.0270 -0.0075 0.0144" euler="0 0 0"/>
      <site name="ls4" class="ls" pos="0.0210 -0.0185 0.0144" euler="0 0 -45"/>
      <site name="ls5" class="ls" pos="0.0120 -0.0245 0.0144" euler="0 0 -85"/>
      <site name="ls6" class="ls" pos="-0.0260 -0.0090 0.0144" euler="0 0 180"/>
      <site name="ls7" class="ls" pos="-0.0260  0.0090 0.0144" euler="0 0 180"/>

      <!-- wheels on a 52 mm axle, axle 7.5 mm above the floor -->
      <body name="wheel_left" pos="0 0.026 0.0075">
        <joint name="wheel_left" class="wheel"/>
        <geom name="wheel_left" class="wheel"/>
      </body>
      <body name="wheel_right" pos="0 -0.026 0.0075">
        <joint name="wheel_right" class="wheel"/>
        <geom name="wheel_right" class="wheel"/>
      </body>
    </body>
  </worldbody>

  <keyframe>
    <!-- qpos: root x y z (m), quaternion w x y z, wheel angles left right (rad) -->
    <key name="home" qpos="0 0 -0.0000736 1 0 0 0 0 0"/>
  </keyframe>

  <actuator>
    <!-- ctrl in Khepera speed units: pulses / 10 ms, +-127 -->
    <velocity name="motor_left" class="drive" joint="wheel_left"/>
    <velocity name="motor_right" class="drive" joint="wheel_right"/>
  </actuator>

  <sensor>
    <!-- wheel angles (rad) and speeds (rad/s): odometry and the E command of the virtual robot -->
    <jointpos name="odometry_left" joint="wheel_left"/>
    <jointpos name="odometry_right" joint="wheel_right"/>
    <jointvel name="wheel_speed_left" joint="wheel_left"/>
    <jointvel name="wheel_speed_right" joint="wheel_right"/>
  </sensor>
</mujoco>
