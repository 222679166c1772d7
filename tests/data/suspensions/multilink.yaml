# multilink left corner (mm, ISO 8855: x forward, y left, z up), the suspension-explorer layout;
# numbers transcribed from suspension-explorer-core commit 9843fa7 (AGPL-3.0), fixture tests/data/multi_link_geometry.yaml.
# The same corner as examples/suspensions/multilink.toml.
architecture: multilink
units: mm
side: left
name: multilink
rods:
  - name: upper_front_link
    chassis_point_name: upper_front_link_inboard
    chassis_point: [110, 468.5, 460]
    upright_point_name: upper_front_link_outboard
    upright_point: [8.5, 729.5, 451.5]
    length: 280.1704838129813
  - name: upper_rear_link
    chassis_point_name: upper_rear_link_inboard
    chassis_point: [-146, 465, 439.5]
    upright_point_name: upper_rear_link_outboard
    upright_point: [-31.5, 726, 448.5]
    length: 285.1530290913986
  - name: lower_front_link
    chassis_point_name: lower_front_link_inboard
    chassis_point: [232, 467.5, 178.5]
    upright_point_name: lower_front_link_outboard
    upright_point: [39.5, 782.5, 197]
    length: 369.62616249394466
  - name: lower_rear_link
    chassis_point_name: lower_rear_link_inboard
    chassis_point: [-56, 439, 204]
    upright_point_name: lower_rear_link_outboard
    upright_point: [1, 789.5, 200.5]
    length: 355.12181008775
  - name: trackrod
    chassis_point_name: trackrod_inboard
    chassis_point: [-137.5, 502.5, 199]
    upright_point_name: trackrod_outboard
    upright_point: [-85.5, 816, 195]
    length: 317.8085115285618
wheel_centre: [0.0, 875.0, 316.0]
spin_axis:
  inboard_point: [0, 725, 316]
  outboard_point: [0, 875, 316]
tyre:
  section_width: 205
  aspect_ratio: 0.55
  rim_diameter: 16
rack_held: true
points:   # the coilover's ends: chassis top, and its point on the lower rear link
  strut_top: [-25, 640, 640]
  strut_bottom: [-4.7, 754.45, 200.85]
damper:
  top: strut_top
  bottom: strut_bottom
