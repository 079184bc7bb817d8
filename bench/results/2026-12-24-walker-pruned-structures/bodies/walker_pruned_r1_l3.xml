<mujoco model="walker_pruned_r1_l3">
  <compiler angle="radian" coordinate="local" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" pos="0 0 0" size="40 40 40" friction="0.7 0.1 0.1" contype="1" conaffinity="1" condim="3" margin="0" solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2"/>
    <body name="torso" pos="0 0 1.6" quat="1 0 0 0">
      <joint name="rootx" type="slide" pos="0 0 -1.6" axis="1 0 0" limited="false" range="0 0" stiffness="0" damping="0" armature="0" ref="0" solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>
      <joint name="rootz" type="slide" pos="0 0 -1.6" axis="0 0 1" limited="false" range="0 0" stiffness="0" damping="0" armature="0" ref="1.25" solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>
      <joint name="rooty" type="hinge" pos="0 0 -0.3500000000000001" axis="0 1 0" limited="false" range="0 0" stiffness="0" damping="0" armature="0" ref="0" solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>
      <geom name="torso_geom" type="capsule" pos="0 0 -0.30000000000000004" quat="0 1 0 0" size="0.07 0.30000000000000004" density="1000" friction="0.9 0.1 0.1" contype="1" conaffinity="0" condim="3" margin="0" solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2"/>
      <body name="left1" pos="0 0 -0.6000000000000001" quat="1 0 0 0">
        <joint name="left1_joint" type="hinge" pos="0 0 0" axis="0 -1 0" limited="true" range="-1.3089969389957472 1.3089969389957472" stiffness="0" damping="0.1" armature="0.01" ref="0" solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>
        <geom name="left1_geom" type="capsule" pos="0 0 -0.24" quat="0 1 0 0" size="0.05600000000000001 0.24" density="1000" friction="0.9 0.1 0.1" contype="1" conaffinity="0" condim="3" margin="0" solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2"/>
        <body name="left2" pos="0 0 -0.48" quat="1 0 0 0">
          <joint name="left2_joint" type="hinge" pos="0 0 0" axis="0 -1 0" limited="true" range="-1.3089969389957472 1.3089969389957472" stiffness="0" damping="0.1" armature="0.01" ref="0" solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>
          <geom name="left2_geom" type="capsule" pos="0 0 -0.192" quat="0 1 0 0" size="0.044800000000000006 0.192" density="1000" friction="0.9 0.1 0.1" contype="1" conaffinity="0" condim="3" margin="0" solref="0.02 1" solimp="0.9 0.95 0.001 0.5 2"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="left1_joint" gear="100" ctrllimited="true" ctrlrange="-1 1"/>
    <motor joint="left2_joint" gear="100" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
