<!-- The Khepera on an open floor: a quick look with `python -m mujoco.viewer --mjcf models/scene.xml`.
     Units: metres. -->
<mujoco model="khepera scene">
  <include file="khepera.xml"/>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.9 0.9 0.9" rgb2="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="10 10"/>
  </asset>
  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="1 1 0.05" material="grid" group="0"/>
  </worldbody>
</mujoco>
