<mujoco model="run8_step945">
  <compiler angle="radian" inertiafromgeom="false" alignfree="false" autolimits="true" />
  <option timestep="0.004166666666666667" gravity="0.0 0.0 -9.81">
    <flag filterparent="disable" />
  </option>
  <worldbody>
    <body name="link0" pos="0.075 0.0 0.0" quat="0.0 0.0 0.7071067811865475 0.7071067811865476">
      <freejoint name="root" />
      <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="0.0002025 0.0008212499999999999 0.0008212499999999999" />
      <geom name="link0_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
      <body name="link1" pos="0.15 0.0 0.0" quat="1.0 -0.0 -0.0 -0.0">
        <joint name="hinge1" type="hinge" axis="0.0 1.0 0.0" />
        <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="0.0002025 0.0008212499999999999 0.0008212499999999999" />
        <geom name="link1_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
        <body name="link4" pos="0.15 0.0 0.0" quat="1.0 -0.0 -0.0 -0.0">
          <joint name="hinge4" type="hinge" axis="0.0 1.0 0.0" />
          <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="0.0002025 0.0008212499999999999 0.0008212499999999999" />
          <geom name="link4_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
          <body name="link7" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 -0.7071067811865475 -0.0">
            <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
            <geom name="link7_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
            <body name="link9" pos="0.1 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
              <joint name="hinge9" type="hinge" axis="0.0 0.0 1.0" />
              <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
              <geom name="link9_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
            </body>
          </body>
          <body name="link8" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 0.7071067811865475 -0.0">
            <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
            <geom name="link8_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
            <body name="link10" pos="0.1 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
              <joint name="hinge10" type="hinge" axis="0.0 0.0 -1.0" />
              <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
              <geom name="link10_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
            </body>
          </body>
        </body>
      </body>
      <body name="link2" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 -0.7071067811865475 -0.0">
        <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
        <geom name="link2_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
        <body name="link5" pos="0.1 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
          <joint name="hinge5" type="hinge" axis="0.0 0.0 1.0" />
          <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
          <geom name="link5_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
        </body>
      </body>
      <body name="link3" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 0.7071067811865475 -0.0">
        <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
        <geom name="link3_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
        <body name="link6" pos="0.1 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
          <joint name="hinge6" type="hinge" axis="0.0 0.0 -1.0" />
          <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
          <geom name="link6_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
        </body>
      </body>
      <site name="base_com" pos="0.075 0.0 0.0" />
    </body>
  </worldbody>
  <contact>
    <exclude body1="link0" body2="link1" />
    <exclude body1="link1" body2="link4" />
    <exclude body1="link2" body2="link5" />
    <exclude body1="link3" body2="link6" />
    <exclude body1="link7" body2="link9" />
    <exclude body1="link8" body2="link10" />
  </contact>
  <actuator>
    <position name="motor1" joint="hinge1" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor4" joint="hinge4" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor5" joint="hinge5" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor6" joint="hinge6" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor9" joint="hinge9" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor10" joint="hinge10" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
  </actuator>
</mujoco>
