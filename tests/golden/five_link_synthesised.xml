<mujoco model="five_link_motion">
  <!-- five_link_motion: written by natsynth mjcf_export (natsynth-mjcf 1); names and <custom> entries: docs/mjcf_conventions.md -->
  <compiler angle="radian" inertiafromgeom="false" autolimits="true" />
  <option timestep="0.01" integrator="discrete" solver="Newton" iterations="50" tolerance="1e-12" gravity="0 0 0">
    <flag contact="disable" refsafe="disable" />
  </option>
  <statistic center="-0.04575 0.5754171031440823 0.11422173719228124" extent="0.4071974775564864" />
  <default>
    <geom contype="0" conaffinity="0" group="1" />
    <site type="sphere" size="0.005863643676813404" rgba="0.90 0.20 0.20 1" group="2" />
    <equality solref="0.0001 1" solimp="0.99 0.9999 0.001 0.5 2" />
    <default class="hinge">
      <joint type="hinge" axis="0 0 1" damping="33.16195714567305" armature="0.0006632391429134609" />
    </default>
    <default class="ball">
      <joint type="ball" damping="33.16195714567305" armature="0.0006632391429134609" />
    </default>
    <default class="slide">
      <joint type="slide" damping="50" armature="0.001" />
    </default>
    <default class="link">
      <geom type="capsule" size="0.009772739461355673" rgba="0.30 0.50 0.80 1" />
    </default>
    <default class="pin">
      <geom type="sphere" size="0.015636383138169077" rgba="0.85 0.85 0.85 1" />
    </default>
    <default class="ground">
      <geom type="sphere" size="0.021500026814982483" rgba="0.45 0.45 0.45 1" />
    </default>
    <default class="wheel">
      <geom type="cylinder" rgba="0.15 0.15 0.15 0.6" />
    </default>
    <default class="slider">
      <geom type="box" size="0.024431848653389182 0.01465910919203351 0.01465910919203351" rgba="0.35 0.65 0.35 1" />
    </default>
    <default class="rod">
      <tendon width="0.007818191569084539" rgba="0.85 0.45 0.20 1" />
    </default>
  </default>
  <custom>
    <text name="natsynth:format" data="natsynth-mjcf 1" />
    <text name="natsynth:mechanism" data="five_link_motion" />
    <numeric name="natsynth:dim" data="3" />
    <text name="natsynth:length_unit" data="m" />
    <tuple name="natsynth:points">
      <element objtype="site" objname="1" prm="1" />
      <element objtype="site" objname="2" prm="1" />
      <element objtype="site" objname="3" prm="1" />
      <element objtype="site" objname="4" prm="1" />
      <element objtype="site" objname="5" prm="1" />
      <element objtype="site" objname="6" prm="0" />
      <element objtype="site" objname="7" prm="0" />
      <element objtype="site" objname="8" prm="0" />
      <element objtype="site" objname="9" prm="0" />
      <element objtype="site" objname="10" prm="0" />
      <element objtype="site" objname="11" prm="0" />
      <element objtype="site" objname="12" prm="0" />
    </tuple>
    <text name="natsynth:drive" data="coordinate z" />
    <tuple name="natsynth:drive">
      <element objtype="joint" objname="drive" />
      <element objtype="equality" objname="drive" />
      <element objtype="site" objname="11" />
    </tuple>
    <numeric name="natsynth:drive_range" data="-0.1 0.1" />
    <numeric name="natsynth:pose_correction" data="4.4075854077618715e-14" />
    <numeric name="natsynth:pose_residual" data="1.065223621752496e-16" />
    <text name="natsynth:wheel" data="left" />
    <tuple name="natsynth:wheel">
      <element objtype="site" objname="11" />
      <element objtype="site" objname="12" />
    </tuple>
    <numeric name="natsynth:wheel" data="0.3 0.09" />
  </custom>
  <worldbody>
    <light name="key" directional="true" pos="0.3614474775564864 0.16821962558759596 1.7430116474182267" dir="-0.25 0.25 -1" />
    <camera name="overview" pos="0.7060881695317694 -0.17642106638768706 0.7156922728176967" xyaxes="0.7071067811865476 0.7071067811865476 0 -0.3481553119113957 0.3481553119113957 0.8703882797784893" />
    <geom class="ground" pos="-0.064 0.413 0.327" />
    <site name="1" pos="-0.064 0.413 0.327" />
    <geom class="ground" pos="-0.303 0.432 0.295" />
    <site name="2" pos="-0.303 0.432 0.295" />
    <geom class="ground" pos="-0.093 0.366 -0.004" />
    <site name="3" pos="-0.093 0.366 -0.004" />
    <geom class="ground" pos="-0.236 0.388 -0.109" />
    <site name="4" pos="-0.236 0.388 -0.109" />
    <geom class="ground" pos="0.2115 0.3845 -0.1" />
    <site name="5" pos="0.2115 0.3845 -0.1" />
    <body name="knuckle" pos="-8.698161955745504e-06 0.7680894964438549 0">
      <!-- attached: floating -->
      <inertial pos="-0.07101461729809277 -0.05955345248129129 0.06547917043628647" mass="1" diaginertia="0.06770123729606484 0.06770123729606484 0.06770123729606484" />
      <joint name="knuckle:slide_x" class="slide" axis="1 0 0" />
      <joint name="knuckle:slide_y" class="slide" axis="0 1 0" />
      <joint name="drive" class="slide" axis="0 0 1" />
      <joint name="knuckle:ball" class="ball" />
      <geom class="link" fromto="-0.1324947682686535 -0.06629356234457628 0.3170718838691471 -0.1369302265899803 -0.09924517093989882 0.35039265017503196" />
      <geom class="link" fromto="-0.1324947682686535 -0.06629356234457628 0.3170718838691471 -0.13321666248409603 -0.1533971770438165 0.00023729139912771608" />
      <geom class="link" fromto="-0.13321666248409603 -0.1533971770438165 0.00023729139912771608 -2.1991637501937402e-05 -0.08199999703697991 -1.5176148171474762e-06" />
      <geom class="link" fromto="-2.1991637501937402e-05 -0.08199999703697991 -1.5176148171474762e-06 0 0 0" />
      <geom class="link" fromto="0 0 0 -0.03512092061148507 -0.03268296984807684 -0.08739693898401493" />
      <geom class="link" fromto="-0.03512092061148507 -0.03268296984807684 -0.08739693898401493 -0.059317751494932514 0.016744709844309758 -0.12194917579046947" />
      <geom class="pin" pos="-0.1324947682686535 -0.06629356234457628 0.3170718838691471" />
      <geom class="pin" pos="-0.1369302265899803 -0.09924517093989882 0.35039265017503196" />
      <geom class="pin" pos="-0.13321666248409603 -0.1533971770438165 0.00023729139912771608" />
      <geom class="pin" pos="-0.059317751494932514 0.016744709844309758 -0.12194917579046947" />
      <geom class="pin" pos="-0.03512092061148507 -0.03268296984807684 -0.08739693898401493" />
      <geom class="pin" />
      <geom class="pin" pos="-2.1991637501937402e-05 -0.08199999703697991 -1.5176148171474762e-06" />
      <site name="6" pos="-0.1324947682686535 -0.06629356234457628 0.3170718838691471" />
      <site name="7" pos="-0.1369302265899803 -0.09924517093989882 0.35039265017503196" />
      <site name="8" pos="-0.13321666248409603 -0.1533971770438165 0.00023729139912771608" />
      <site name="9" pos="-0.059317751494932514 0.016744709844309758 -0.12194917579046947" />
      <site name="10" pos="-0.03512092061148507 -0.03268296984807684 -0.08739693898401493" />
      <site name="11" />
      <site name="12" pos="-2.1991637501937402e-05 -0.08199999703697991 -1.5176148171474762e-06" />
      <geom name="wheel" class="wheel" size="0.3" fromto="-1.2068581555941265e-05 -0.044999998373952424 -8.328373996541034e-07 1.2068581555941265e-05 0.044999998373952424 8.328373996541034e-07" />
    </body>
  </worldbody>
  <tendon>
    <spatial name="rod_1_6" class="rod">
      <site site="1" />
      <site site="6" />
    </spatial>
    <spatial name="rod_2_7" class="rod">
      <site site="2" />
      <site site="7" />
    </spatial>
    <spatial name="rod_3_8" class="rod">
      <site site="3" />
      <site site="8" />
    </spatial>
    <spatial name="rod_4_9" class="rod">
      <site site="4" />
      <site site="9" />
    </spatial>
    <spatial name="rod_5_10" class="rod">
      <site site="5" />
      <site site="10" />
    </spatial>
  </tendon>
  <equality>
    <joint name="drive" joint1="drive" polycoef="0 0 0 0 0" />
    <tendon name="rod:rod_1_6" tendon1="rod_1_6" polycoef="0 0 0 0 0" />
    <tendon name="rod:rod_2_7" tendon1="rod_2_7" polycoef="0 0 0 0 0" />
    <tendon name="rod:rod_3_8" tendon1="rod_3_8" polycoef="0 0 0 0 0" />
    <tendon name="rod:rod_4_9" tendon1="rod_4_9" polycoef="0 0 0 0 0" />
    <tendon name="rod:rod_5_10" tendon1="rod_5_10" polycoef="0 0 0 0 0" />
  </equality>
</mujoco>
