# double_wishbone left corner (mm, ISO 8855: x forward, y left, z up), the suspension-explorer layout;
# numbers transcribed from suspension-explorer-core commit 9843fa7 (AGPL-3.0), fixture tests/data/geometry.yaml.
# The same corner as examples/suspensions/double_wishbone.toml.
architecture: double_wishbone
units: mm
side: left
name: double_wishbone
rods:
  - name: upper_wishbone_front_leg
    chassis_point_name: upper_wishbone_inboard_front
    chassis_point: [225, 350, 500]
    upright_point_name: upper_wishbone_outboard
    upright_point: [-25, 750, 500]
    length: 471.6990566028302
  - name: upper_wishbone_rear_leg
    chassis_point_name: upper_wishbone_inboard_rear
    chassis_point: [-275, 350, 500]
    upright_point_name: upper_wishbone_outboard
    upright_point: [-25, 750, 500]
    length: 471.6990566028302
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
# mount points and mounts (ours, not the fixture's): as examples/suspensions/double_wishbone.toml
points:
  damper_top: [-100, 640, 580]
  damper_bottom: [-100, 720, 200]
  spring_top: [10, 650, 600]
  spring_seat: [10, 760, 240]
  arb_arm_end: [120, 620, 300]
  arb_link_lower: [120, 700, 215]
damper: {top: damper_top, bottom: damper_bottom}
mounts:
  spring: {kind: spring, chassis: spring_top, body: spring_seat, "on": lower_wishbone}
  arb_link: {kind: arb_drop_link, chassis: arb_arm_end, body: arb_link_lower, "on": lower_wishbone}
