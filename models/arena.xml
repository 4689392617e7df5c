<!-- Base of every ens3-mj arena (dm_control composer Arena). Units: metres, degrees.
     Global options live here: the robot model is attached into it. -->
<mujoco model="arena">
  <compiler angle="degree" autolimits="true"/>
  <!-- no timestep here: the task sets it from robot.physics_timestep (its one default is in
       tasks/_defaults.yaml). implicitfast for velocity servos -->
  <option integrator="implicitfast" cone="pyramidal">
    <!-- sensors are evaluated once per control step by ens3_mj.sensors, not every mj_step;
         island off: one small robot gains nothing from constraint islands, and the same
         trajectories bit for bit cost less (BENCHMARKS.md, issue 13). The midphase stays on:
         without it a floor-chassis contact of -0.8 mm appears under a robot standing level
         (the chassis clears the floor by 3 mm) and the trajectory changes -->
    <flag sensor="disable" island="disable"/>
  </option>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <map znear="0.01"/>
  </visual>
  <asset>
    <texture name="floor" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.92 0.92 0.92" rgb2="0.85 0.85 0.85"/>
    <material name="floor" texture="floor" texrepeat="10 10"/>
    <material name="wall" rgba="0.75 0.6 0.45 1"/>
    <material name="obstacle" rgba="0.55 0.45 0.35 1"/>
    <material name="bulb" rgba="1 0.95 0.4 1" emission="1"/>
  </asset>
  <worldbody>
    <light name="overhead" pos="0 0 2" dir="0 0 -1" diffuse="0.5 0.5 0.5"/>
    <camera name="top" pos="0 0 1.6" quat="1 0 0 0" fovy="45"/>
  </worldbody>
</mujoco>
