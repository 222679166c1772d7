# macpherson left corner (mm, ISO 8855: x forward, y left, z up), the suspension-explorer layout;
# numbers transcribed from suspension-explorer-core commit 9843fa7 (AGPL-3.0), fixture tests/data/macpherson_geometry.yaml.
# The same corner as examples/suspensions/macpherson.toml.
architecture: macpherson
units: mm
side: left
name: macpherson
rods:
  - name: lower_wishbone_front_leg
    chassis_point_name: lower_wishbone_inboard_front
    chassis_point: [250, 400, 200]
    upright_point_name: lower_wishbone_outboard
    upright_point: [0, 900, 200]
    length: 559.0169943749474
  - name: lower_wishbone_rear_leg
    chassis_point_name: lower_wishbone_inboard_rear
    chassis_point: [-250, 450, 200]
    upright_point_name: lower_wishbone_outboard
    upright_point: [0, 900, 200]
    length: 514.78150704935
  - name: trackrod
    chassis_point_name: trackrod_inboard
    chassis_point: [50, 200, 250]
    upright_point_name: trackrod_outboard
    upright_point: [150, 800, 275]
    length: 608.789783094296
wheel_centre: [-20.0, 950.0, 313.426]
spin_axis:
  inboard_point: [-20, 800, 308.426]
  outboard_point: [-20, 950, 313.426]
tyre:
  section_width: 270
  aspect_ratio: 0.55
  rim_diameter: 13
rack_held: true
strut:
  top_mount_chassis: [-40, 700, 850]
  clamp_on_upright: [-14, 830, 427.5]
damper:
  top: strut_top
  bottom: strut_bottom
# the spring seat on the strut (ours, not the fixture's): as examples/suspensions/macpherson.toml
points:
  spring_seat: [-24.4, 778, 596.5]
mounts:
  spring: {kind: spring, chassis: strut_top, body: spring_seat, "on": upright}
