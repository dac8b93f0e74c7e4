<mujoco model="run3_step232">
  <compiler angle="radian" inertiafromgeom="false" alignfree="false" autolimits="true" />
  <option timestep="0.004166666666666667" gravity="0.0 0.0 -9.81">
    <flag filterparent="disable" />
  </option>
  <worldbody>
    <body name="link0" pos="0.075 0.0 0.0" quat="0.0 0.0 0.7071067811865475 0.7071067811865476">
      <freejoint name="root" />
      <inertial pos="0.075 0.0 0.0" mass="0.06428571428571427" diaginertia="8.678571428571425e-05 0.0003519642857142856 0.0003519642857142856" />
      <geom name="link0_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
      <body name="link1" pos="0.15 0.0 0.0" quat="1.0 -0.0 -0.0 -0.0">
        <joint name="hinge1" type="hinge" axis="0.0 1.0 0.0" />
        <inertial pos="0.075 0.0 0.0" mass="0.06428571428571427" diaginertia="8.678571428571425e-05 0.0003519642857142856 0.0003519642857142856" />
        <geom name="link1_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
        <body name="link2" pos="0.15 0.0 0.0" quat="1.0 -0.0 -0.0 -0.0">
          <joint name="hinge2" type="hinge" axis="0.0 1.0 0.0" />
          <inertial pos="0.075 0.0 0.0" mass="0.06428571428571427" diaginertia="8.678571428571425e-05 0.0003519642857142856 0.0003519642857142856" />
          <geom name="link2_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
          <body name="link5" pos="0.15 0.0 0.0" quat="1.0 -0.0 -0.0 -0.0">
            <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
            <geom name="link5_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
          </body>
        </body>
        <body name="link3" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 -0.7071067811865475 -0.0">
          <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
          <geom name="link3_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
          <body name="link6" pos="0.1 0.0 0.0" quat="0.7071067811865476 0.0 0.7071067811865475 0.0">
            <joint name="hinge6" type="hinge" axis="1.0 0.0 0.0" />
            <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
            <geom name="link6_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
            <body name="link8" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
              <joint name="hinge8" type="hinge" axis="0.0 0.0 1.0" />
              <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
              <geom name="link8_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
              <body name="link10" pos="0.1 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
                <joint name="hinge10" type="hinge" axis="0.0 0.0 -1.0" />
                <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
                <geom name="link10_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                <body name="link12" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 0.49999999999999994">
                  <joint name="hinge12" type="hinge" axis="0.0 0.0 -1.0" />
                  <inertial pos="0.075 0.0 0.0" mass="0.06428571428571427" diaginertia="8.678571428571425e-05 0.0003519642857142856 0.0003519642857142856" />
                  <geom name="link12_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                  <body name="link15" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 -0.7071067811865475 -0.0">
                    <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
                    <geom name="link15_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                    <body name="link17" pos="0.1 0.0 0.0" quat="0.7071067811865476 0.0 0.7071067811865475 0.0">
                      <joint name="hinge17" type="hinge" axis="1.0 0.0 0.0" />
                      <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
                      <geom name="link17_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                      <body name="link19" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
                        <joint name="hinge19" type="hinge" axis="0.0 0.0 1.0" />
                        <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
                        <geom name="link19_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
        <body name="link4" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 0.7071067811865475 -0.0">
          <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
          <geom name="link4_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
          <body name="link7" pos="0.15 0.0 0.0" quat="1.0 -0.0 -0.0 -0.0">
            <joint name="hinge7" type="hinge" axis="1.0 0.0 0.0" />
            <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
            <geom name="link7_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
            <body name="link9" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
              <joint name="hinge9" type="hinge" axis="0.0 0.0 -1.0" />
              <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
              <geom name="link9_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
              <body name="link11" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 0.49999999999999994">
                <joint name="hinge11" type="hinge" axis="0.0 0.0 -1.0" />
                <inertial pos="0.075 0.0 0.0" mass="0.06428571428571427" diaginertia="8.678571428571425e-05 0.0003519642857142856 0.0003519642857142856" />
                <geom name="link11_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                <body name="link13" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 -0.7071067811865475 -0.0">
                  <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
                  <geom name="link13_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                  <body name="link16" pos="0.1 0.0 0.0" quat="0.7071067811865476 0.0 0.7071067811865475 0.0">
                    <joint name="hinge16" type="hinge" axis="1.0 0.0 0.0" />
                    <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
                    <geom name="link16_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                    <body name="link18" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
                      <joint name="hinge18" type="hinge" axis="0.0 0.0 1.0" />
                      <inertial pos="0.075 0.0 0.0" mass="0.06428571428571427" diaginertia="8.678571428571425e-05 0.0003519642857142856 0.0003519642857142856" />
                      <geom name="link18_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                      <body name="link20" pos="0.15 0.0 0.0" quat="0.7071067811865476 0.0 0.7071067811865475 0.0">
                        <joint name="hinge20" type="hinge" axis="1.0 0.0 0.0" />
                        <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
                        <geom name="link20_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                        <body name="link21" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
                          <joint name="hinge21" type="hinge" axis="0.0 0.0 1.0" />
                          <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
                          <geom name="link21_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                          <body name="link22" pos="0.1 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
                            <joint name="hinge22" type="hinge" axis="0.0 0.0 -1.0" />
                            <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
                            <geom name="link22_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                            <body name="link23" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 0.49999999999999994">
                              <joint name="hinge23" type="hinge" axis="0.0 0.0 -1.0" />
                              <inertial pos="0.075 0.0 0.0" mass="0.06428571428571427" diaginertia="8.678571428571425e-05 0.0003519642857142856 0.0003519642857142856" />
                              <geom name="link23_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.045" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                              <body name="link24" pos="0.075 0.0 0.0" quat="0.7071067811865476 -0.0 -0.7071067811865475 -0.0">
                                <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
                                <geom name="link24_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                                <body name="link25" pos="0.1 0.0 0.0" quat="0.7071067811865476 0.0 0.7071067811865475 0.0">
                                  <joint name="hinge25" type="hinge" axis="1.0 0.0 0.0" />
                                  <inertial pos="0.075 0.0 0.0" mass="0.15" diaginertia="6.250000000000001e-05 0.0005312500000000001 0.0005312500000000001" />
                                  <geom name="link25_geom" type="capsule" fromto="0.0 0.0 0.0 0.15 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                                  <body name="link26" pos="0.15 0.0 0.0" quat="0.8660254037844387 -0.0 -0.0 -0.49999999999999994">
                                    <joint name="hinge26" type="hinge" axis="0.0 0.0 1.0" />
                                    <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
                                    <geom name="link26_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                                  </body>
                                </body>
                              </body>
                            </body>
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
                <body name="link14" pos="0.15 0.0 0.0" quat="1.0 -0.0 -0.0 -0.0">
                  <inertial pos="0.05 0.0 0.0" mass="0.1" diaginertia="4.166666666666668e-05 0.0002083333333333334 0.0002083333333333334" />
                  <geom name="link14_geom" type="capsule" fromto="0.0 0.0 0.0 0.1 0.0 0.0" size="0.025" friction="0.81 0.005 0.0001" condim="3" rgba="0.45 0.5 0.55 1.0" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <site name="base_com" pos="0.075 0.0 0.0" />
    </body>
  </worldbody>
  <contact>
    <exclude body1="link0" body2="link1" />
    <exclude body1="link1" body2="link2" />
    <exclude body1="link3" body2="link6" />
    <exclude body1="link4" body2="link7" />
    <exclude body1="link6" body2="link8" />
    <exclude body1="link7" body2="link9" />
    <exclude body1="link8" body2="link10" />
    <exclude body1="link9" body2="link11" />
    <exclude body1="link10" body2="link12" />
    <exclude body1="link13" body2="link16" />
    <exclude body1="link15" body2="link17" />
    <exclude body1="link16" body2="link18" />
    <exclude body1="link17" body2="link19" />
    <exclude body1="link18" body2="link20" />
    <exclude body1="link20" body2="link21" />
    <exclude body1="link21" body2="link22" />
    <exclude body1="link22" body2="link23" />
    <exclude body1="link24" body2="link25" />
    <exclude body1="link25" body2="link26" />
  </contact>
  <actuator>
    <position name="motor1" joint="hinge1" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor2" joint="hinge2" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor6" joint="hinge6" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor7" joint="hinge7" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor8" joint="hinge8" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor9" joint="hinge9" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor10" joint="hinge10" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor11" joint="hinge11" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor12" joint="hinge12" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor16" joint="hinge16" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor17" joint="hinge17" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor18" joint="hinge18" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor19" joint="hinge19" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor20" joint="hinge20" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor21" joint="hinge21" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor22" joint="hinge22" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor23" joint="hinge23" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor25" joint="hinge25" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
    <position name="motor26" joint="hinge26" ctrllimited="false" forcelimited="true" forcerange="-1.0 1.0" kp="1.2" kv="0.25" />
  </actuator>
</mujoco>
