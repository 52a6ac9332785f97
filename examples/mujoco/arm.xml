<!-- A 2-DOF planar arm (the x-z plane, gravity on) whose shoulder and elbow hinges are each driven by a
     pneumatic cylinder on a lever arm of 5 cm, pressing its tip on a table. At q = 0 the tip is 1 cm above the
     table top (z = 0) at x = 0.35 m. The cylinders are not in this file: examples/mujoco/arm_press.py adds
     them (pneuctl.mujoco.add_cylinder with gear = the lever arm, or plain motors for the Python
     co-simulation), and sets each joint's armature and damping to the piston's mass and viscous friction
     seen through the lever (M r^2, B r^2, from ActuatorParams). -->
<mujoco model="pneuctl-arm-press">
  <compiler angle="degree"/>
  <option timestep="1e-4" gravity="0 0 -9.81" integrator="Euler"/>
  <default>
    <joint type="hinge" axis="0 1 0" limited="false"/>
    <!-- frictionless (condim 1): with friction (condim 3, mu 0.1) the sliding tip chatters on MuJoCo's soft
         friction constraint (contact lost at 190 of 1600 samples over 2 s, measured; see docs/mujoco-contact.md) -->
    <geom contype="1" conaffinity="1" condim="1" solref="0.004 1"/>
  </default>
  <worldbody>
    <light pos="0.3 -1 1" dir="0 1 -1"/>
    <geom name="table" type="box" size="0.25 0.1 0.02" pos="0.35 0 -0.02" rgba="0.6 0.5 0.4 1"/>
    <geom name="base" type="cylinder" size="0.03 0.125" pos="0 0 0.125" contype="0" conaffinity="0"/>
    <body name="upper" pos="0 0 0.25" euler="0 -2.84 0">
      <joint name="shoulder"/>
      <geom name="upper" type="capsule" fromto="0 0 0 0.3 0 0" size="0.015" mass="0.8" contype="0" conaffinity="0"/>
      <body name="fore" pos="0.3 0 0" euler="0 81.22 0">
        <joint name="elbow"/>
        <geom name="fore" type="capsule" fromto="0 0 0 0.24 0 0" size="0.012" mass="0.4" contype="0" conaffinity="0"/>
        <geom name="tip" type="sphere" size="0.01" pos="0.25 0 0" mass="0.05" rgba="0.8 0.2 0.2 1"/>
        <site name="tip" pos="0.25 0 0" size="0.012"/>
      </body>
    </body>
  </worldbody>
  <sensor>
    <touch name="tip_touch" site="tip"/>
  </sensor>
</mujoco>
