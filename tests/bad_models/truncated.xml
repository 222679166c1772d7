<mujoco model="five_link_motion">
  <!-- five_link_motion: written by natsynth mjcf_export (natsynth-mjcf 1); names and <custom> entries: docs/mjcf_conventions.md -->
  <compiler angle="radian" inertiafromgeom="false" autolimits="true" />
  <option timestep="0.01" integrator="discrete" solver="Newton" iterations="50" tolerance="1e-12" gravity="0 0 0">
    <flag contact="disable" refsafe="disable" />
  </option>
  <statistic center="-0.04575 0.5670060590262165 0.10549196448385041" extent="0.40489319510379723" />
  <default>
    <geom contype="0" conaffinity="0" group="1" />
    <site type="sphere" size="0.00583046200949468" rgba="0.90 0.20 0.20 1" group="2" />
    <equality solref="0.0001 1" solimp="0.99 0.9999 0.001 0.5 2" />
    <default class="hinge">
      <joint type="hinge" axis="0 0 1" damping="32.78769988827232" armature="0.0006557539977654465" />
    </default>
    <default class="ball">
      <joint type="ball" damping="32.78769988827232" armature="0.0006557539977654465" />
    </default>
    <default class="slide">
      <joint type="slide" damping="50" armature="0.001" />
    </default>
    <default class="link">
      <geom type="capsule" size="0.009717436682491134" rgba="0.30 0.50 0.80 1" />
    </default>
    <default class="pin">
      <geom type="sphere" size="0.015547898691985815" rgba="0.85 0.85 0.85 1" />
    </default>
    <default class="ground">
      <geom type="sphere" size="0.021378360701480498" rgba="0.45 0.45 0.45 1" />
    </default>
    <default class="wheel">
      <geom type="cylinder" rgba="0.15 0.15 0.15 0.6" />
    </default>
    <default class="slider">
      <geom type="box" size="0.024293591706227836 0.0145761550237367 0.0145761550237367" rgba="0.35 0.65 0.35 1" />
    </default>
    <default class="rod">
      <tendon width="0.0077739493459929076" rgba="0.85 0.45 0.20 1" />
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
    <numeric name="natsynth:pose_correction" data="6.501563284347367e-05" />
    <numeric name="natsynth:pose_residual" data="8.881784197001252e-16" />
    <text name="natsynth:wheel" data="left" />
    <tuple name="natsynth:wheel">
      <element objtype="site" objname="11" />
      <element objtype="site" objname="12" />
    </tuple>
    <numeric name="natsynth:wheel" data="0.3 0.09" />
  </custom>
  <worldbody>
    <light name="key" directional="true" pos="0.3591431951037972 0.16211286392241925 1.7250647448990393" dir="-0.25 0.25 -1" />
    <camera name="overview" pos="0.701833606090684 -0.1805775470644675 0.7035588493563977" xyaxes="0.7071067811865476 0.7071067811865476 0 -0.3481553119113957 0.3481553119113957 0.8703882797784893" />
    <geom class="ground" pos="-0.064 0.413 0.327" />
    <site name="1" pos="-0.064 0.413 0.327" />
    <geom class="ground" pos="-0.303 0.432 0.295" />
    <site name="2" pos="-0.303 0.432 0.295" />
    <geom class="ground" pos="-0.093 0.366 -0.004" />
    <sit