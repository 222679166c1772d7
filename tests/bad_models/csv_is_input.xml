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
    <site name="3" pos="-0.093 0.366 -0.004" />
    <geom class="ground" pos="-0.236 0.388 -0.109" />
    <site name="4" pos="-0.236 0.388 -0.109" />
    <geom class="ground" pos="0.2115 0.3845 -0.1" />
    <site name="5" pos="0.2115 0.3845 -0.1" />
    <body name="knuckle" pos="4.617081484343716e-05 0.7680121180524331 0">
      <!-- attached: floating -->
      <inertial pos="-0.05306345091499532 -0.07558358940744014 0.05656266495516644" mass="1" diaginertia="0.07078825462686683 0.07078825462686683 0.07078825462686683" />
      <joint name="knuckle:slide_x" class="slide" axis="1 0 0" />
      <joint name="knuckle:slide_y" class="slide" axis="0 1 0" />
      <joint name="drive" class="slide" axis="0 0 1" />
      <joint name="knuckle:ball" class="ball" />
      <geom class="link" fromto="-0.06399922348371245 -0.13203637165954263 0.3449862257430939 -0.11699884872655097 -0.13204353736187668 0.33798339254706633" />
      <geom class="link" fromto="-0.06399922348371245 -0.13203637165954263 0.3449862257430939 1.193629031478268e-05 -0.08199999887911191 -6.4304444860147664e-06" />
      <geom class="link" fromto="1.193629031478268e-05 -0.08199999887911191 -6.4304444860147664e-06 0 0 0" />
      <geom class="link" fromto="0 0 0 -0.004988539497840226 -0.03099053175929123 -0.13000269772183518" />
      <geom class="link" fromto="-0.004988539497840226 -0.03099053175929123 -0.13000269772183518 0.002511674194821536 -0.03098912634551909 -0.13400229677539308" />
      <geom class="link" fromto="1.193629031478268e-05 -0.08199999887911191 -6.4304444860147664e-06 -0.18798115518199995 -0.12102555984673913 -0.02301953866228085" />
      <geom class="pin" pos="-0.06399922348371245 -0.13203637165954263 0.3449862257430939" />
      <geom class="pin" pos="-0.11699884872655097 -0.13204353736187668 0.33798339254706633" />
      <geom class="pin" pos="-0.18798115518199995 -0.12102555984673913 -0.02301953866228085" />
      <geom class="pin" pos="-0.004988539497840226 -0.03099053175929123 -0.13000269772183518" />
      <geom class="pin" pos="0.002511674194821536 -0.03098912634551909 -0.13400229677539308" />
      <geom class="pin" />
      <geom class="pin" pos="1.193629031478268e-05 -0.08199999887911191 -6.4304444860147664e-06" />
      <site name="6" pos="-0.06399922348371245 -0.13203637165954263 0.3449862257430939" />
      <site name="7" pos="-0.11699884872655097 -0.13204353736187668 0.33798339254706633" />
      <site name="8" pos="-0.18798115518199995 -0.12102555984673913 -0.02301953866228085" />
      <site name="9" pos="-0.004988539497840226 -0.03099053175929123 -0.13000269772183518" />
      <site name="10" pos="0.002511674194821536 -0.03098912634551909 -0.13400229677539308" />
      <site name="11" />
      <site name="12" pos="1.193629031478268e-05 -0.08199999887911191 -6.4304444860147664e-06" />
      <geom name="wheel" class="wheel" size="0.3" fromto="6.550403221527081e-06 -0.044999999384878496 -3.528902461837372e-06 -6.550403221527081e-06 0.044999999384878496 3.528902461837372e-06" />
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
