# advRob office floor (INSA CVL practical, D. Folio), at the sonar plane (z = 0.207 m).
# Rebuilt from the CoppeliaSim scene advRob.ttt as decoded in shared/reference/advrob_scene.toml
# (source: Quang-Huy-Nguyen-VN/MobileRobot5A, scenes/advRob.ttt and advRob-TP.pdf Fig. 2.1).
# Frame: CoppeliaSim world (x east, y north). Metres; degrees in keys ending in _deg.
# Format: sim/scenes/FORMAT.md.
name: advrob
description: >-
  advRob office floor: a 12.20 x 7.86 m main room and two offices behind a partition with two
  open 0.77 m doorways; furniture as it appears at sonar height.
bounds: [-12.175, 2.825, -10.25, 4.75]   # the 15 x 15 m floor
circle_sides: 32
f0_world:   # main room, north-east inner corner; x0 west along the partition, y0 south along the east wall
  origin: [0.75, 0.2]
  x_axis: [-1.0, 0.0]
  y_axis: [0.0, -1.0]
start_world: {x: -3.525, y: -3.225, yaw_deg: 135.0}   # = F0 (4.275, 3.425, -45 deg)
goals_f0:   # suggested goals, checked for clearance (advrob_scene.toml); ghost_default is in the .ttt
  - {name: home, x: 4.6, y: 3.1, yaw_deg: -45.0}   # world [-3.85, -2.9, 135.0]: near the start
  - {name: ghost_default, x: 8.75, y: 0.8, yaw_deg: 180.0}   # world [-8.0, -0.6, 0.0]
  - {name: room_centre, x: 6.1, y: 3.9, yaw_deg: 180.0}   # world [-5.35, -3.7, 0.0]
  - {name: south_east_area, x: 2.25, y: 6.0, yaw_deg: 90.0}   # world [-1.5, -5.8, -90.0]
  - {name: beside_conference_table, x: 8.75, y: 4.0, yaw_deg: 0.0}   # world [-8.0, -3.8, 180.0]
  - {name: before_left_door, x: 11.305, y: 1.2, yaw_deg: -90.0}   # world [-10.555, -1.0, 90.0]
  - {name: west_office_via_left_door, x: 10.75, y: -1.6, yaw_deg: -90.0}   # world [-10.0, 1.8, 90.0]
  - {name: before_right_door, x: 4.28, y: 1.2, yaw_deg: -90.0}   # world [-3.53, -1.0, 90.0]
  - {name: east_office_via_right_door, x: 3.75, y: -1.8, yaw_deg: -90.0}   # world [-3.0, 2.0, 90.0]
waypoints_f0:   # ours, not the practical's: the tour passes through them (docs/localisation.md)
  # The main room's centre is 3.9 m from every wall, beyond the sonars' 1 m. Leaving the
  # partition where its seen stretch ended, the robot crossed 9 m of open floor with no
  # heading information. Through these it follows the partition to the open door leaf, passes
  # the cupboard's front (parallel to the partition: a heading update) and crosses 2.7 m down
  # to room_centre.
  - {name: partition_east_of_right_door, x: 3.7, y: 1.1, yaw_deg: 0.0}   # off the partition before the open door leaf
  - {name: cupboard_front, x: 6.1, y: 1.2, yaw_deg: 90.0}   # 0.59 m in front of cupboard_main, above room_centre
missions:
  - name: tour
    description: >-
      find F0 from the start (drive to the partition, follow it east to the north-east corner,
      follow the east wall), then every reference goal of the scene: the main room, the west
      office through the left door, the east office through the right door, back near the start
    bootstrap:   # relative to the start pose (facing north-west); ends as soon as F0 is found
      - {turn_deg: -60}              # face north-north-east, towards the partition
      - {approach_wall_m: 0.6}
      - {turn_deg: -75}              # face east, the partition on the left
      - {wall_follow: left, distance_m: 0.45, length_m: 8.0, until_corner: true}
      - {turn_deg: -90}              # face south, the east wall on the left
      - {wall_follow: left, distance_m: 0.45, length_m: 2.5}
    steps:
      - {via: partition_east_of_right_door}
      - {via: cupboard_front, tolerance_m: 0.2}
      - room_centre
      - beside_conference_table
      - ghost_default
      - before_left_door
      - {door: left_door}
      - west_office_via_left_door
      - {door: left_door}
      - before_right_door
      - {door: right_door}
      - east_office_via_right_door
      - {door: right_door}
      - south_east_area
      - home
  - name: open_floor
    description: goals in the main room that the posture controller reaches without obstacle avoidance
    steps: [room_centre, beside_conference_table, ghost_default, south_east_area]
rooms:
  - {name: main_room, rect: [-11.451, 0.753, -7.666, 0.197]}
  - {name: west_office, rect: [-11.451, -6.13, 0.347, 4.244]}
  - {name: east_office, rect: [-5.98, 0.753, 0.347, 4.221]}
walls:   # 2.4 m high, 0.15 m thick; windows are solid at sonar height
  - {name: west_outer, rect: [-11.601, -11.451, -7.816, 4.243]}   # extended down to the south wall to close a 9 mm corner slot
  - {name: east_outer, rect: [0.753, 0.903, -7.816, 4.243]}   # extended down to the south wall to close a 9 mm corner slot
  - {name: south_outer_west_part, rect: [-11.86, -6.56, -7.816, -7.666]}
  - {name: south_sliding_door_frame_w, rect: [-6.566, -5.67, -7.835, -7.645]}
  - {name: south_sliding_door_frame_e, rect: [-4.17, -3.266, -7.835, -7.645]}
  - {name: south_outer_east_part, rect: [-3.287, 0.903, -7.816, -7.666]}   # extended 0.179 m east to close the 3 cm gap at the SE corner
  - {name: north_window_1, rect: [-11.425, -10.025, 4.235, 4.415]}
  - {name: north_wall_200, rect: [-10.055, -8.044, 4.245, 4.395]}
  - {name: north_window_2, rect: [-8.049, -6.649, 4.234, 4.414]}
  - {name: north_wall_400, rect: [-6.669, -2.658, 4.244, 4.394]}
  - {name: north_window_3, rect: [-2.675, -1.275, 4.234, 4.414]}
  - {name: north_wall_200_east, rect: [-1.259, 0.752, 4.221, 4.371]}
  - {name: partition_w_stub_50, rect: [-11.505, -10.994, 0.2, 0.35]}
  - {name: left_door_post_w, rect: [-11.005, -10.94, 0.185, 0.365]}
  - {name: left_door_post_e, rect: [-10.17, -10.105, 0.185, 0.365]}
  - {name: partition_400_west, rect: [-10.111, -6.1, 0.194, 0.344]}
  - {name: partition_200_middle, rect: [-5.991, -3.98, 0.197, 0.347]}
  - {name: right_door_post_w, rect: [-3.98, -3.915, 0.185, 0.365]}
  - {name: right_door_post_e, rect: [-3.145, -3.08, 0.185, 0.365]}
  - {name: partition_400_east, rect: [-3.094, 0.917, 0.197, 0.347]}
  - {name: office_divider_ns, rect: [-6.13, -5.98, 0.253, 4.264]}
doorways:
  - {name: left_door, opening: [[-10.94, 0.275], [-10.17, 0.275]], depth: 0.18, state: open, connects: ['main_room', 'west_office']}
  - {name: right_door, opening: [[-3.915, 0.275], [-3.145, 0.275]], depth: 0.18, state: open, connects: ['main_room', 'east_office']}
  # The glazed sliding door in the south wall: closed, as in the scene (it leads outside).
  - {name: south_sliding_door, opening: [[-5.67, -7.74], [-4.17, -7.74]], depth: 0.19, state: closed}
door_leaves:   # both hinged doors saved open at -90 deg, leaves swung into the main room
  - {name: left_door_leaf_open, rect: [-10.948, -10.898, -0.602, 0.198]}
  - {name: right_door_leaf_open, rect: [-3.923, -3.873, -0.602, 0.198]}
obstacles:
  - {name: cupboard_main, shape: rect, rect: [-5.675, -4.475, -0.415, 0.165], sonar_visible: true, blocks_robot: true, z: [0.0, 1.97]}   # certainty: high
  - {name: plant0_pot, shape: circle, center: [-8.625, -0.125], radius: 0.15, sonar_visible: true, blocks_robot: true, z: [0.0, 0.33]}   # certainty: high
  - {name: plant0_foliage, shape: circle, center: [-8.625, -0.125], radius: 0.3, sonar_visible: true, blocks_robot: false, z: [0.0, 1.105]}   # leaves at sonar height: a 0.3 m circle stands for the mesh (its bounding box is [-8.995, -8.211, -0.56, 0.226], medium certainty)
  - {name: plant2_pot, shape: circle, center: [-0.725, -6.6], radius: 0.15, sonar_visible: true, blocks_robot: true, z: [0.0, 0.33]}   # certainty: high
  - {name: plant2_foliage, shape: circle, center: [-0.725, -6.6], radius: 0.3, sonar_visible: true, blocks_robot: false, z: [0.0, 1.105]}   # leaves at sonar height: a 0.3 m circle stands for the mesh (its bounding box is [-1.095, -0.311, -7.035, -6.249], medium certainty)
  - {name: conference_table_top, shape: rect, rect: [-10.66, -8.59, -6.032, -4.718], sonar_visible: false, blocks_robot: false, z: [0.598, 0.698]}   # certainty: high
  - {name: conference_table_legs, shape: squares, side: 0.055, centers: [[-10.6275, -5.9995], [-10.6275, -4.7505], [-8.6225, -5.9995], [-8.6225, -4.7505]], sonar_visible: true, blocks_robot: true, z: [0.0, 0.69]}   # certainty: high
  - {name: conference_chair_a, shape: polygon, polygon: [[-10.41, -6.424], [-10.014, -6.653], [-9.712, -6.13], [-10.108, -5.902]], sonar_visible: true, blocks_robot: true, z: [0.0, 0.85]}   # certainty: medium
  - {name: conference_chair_b, shape: polygon, polygon: [[-9.369, -5.896], [-9.265, -6.49], [-8.814, -6.41], [-8.919, -5.816]], sonar_visible: true, blocks_robot: true, z: [0.0, 0.85]}   # certainty: medium
  - {name: conference_chair_c, shape: rect, rect: [-9.908, -9.45, -4.8, -4.197], sonar_visible: true, blocks_robot: true, z: [0.0, 0.85]}   # certainty: medium
  - {name: projector_screen, shape: rect, rect: [-11.44, -11.36, -6.655, -4.395], sonar_visible: false, blocks_robot: false, z: [0.893, 2.294]}   # certainty: high
  - {name: west_office_desk_top, shape: rect, rect: [-8.725, -7.925, 2.053, 4.047], sonar_visible: false, blocks_robot: false, z: [0.598, 0.698]}   # certainty: high
  - {name: west_office_desk_legs, shape: squares, side: 0.055, centers: [[-8.6925, 2.0855], [-7.9575, 2.0855], [-8.6925, 4.0145], [-7.9575, 4.0145]], sonar_visible: true, blocks_robot: true, z: [0.0, 0.69]}   # certainty: high
  - {name: west_office_chair, shape: polygon, polygon: [[-8.019, 3.21], [-7.916, 2.824], [-7.481, 2.94], [-7.584, 3.326]], sonar_visible: true, blocks_robot: true, z: [0.0, 0.9]}   # certainty: medium
  - {name: west_office_cupboard, shape: rect, rect: [-8.3, -7.1, 0.36, 0.94], sonar_visible: true, blocks_robot: true, z: [0.0, 1.97]}   # certainty: high
  - {name: west_office_plant, shape: circle, center: [-6.65, 1.0], radius: 0.15, sonar_visible: true, blocks_robot: true, z: [0.0, 1.105]}   # certainty: high (pot) / medium (foliage)
  - {name: west_office_plant_foliage, shape: circle, center: [-6.65, 1.0], radius: 0.3, sonar_visible: true, blocks_robot: false, z: [0.0, 1.105]}   # leaves at sonar height: a 0.3 m circle stands for the mesh (its bounding box is [-7.02, -6.236, 0.565, 1.351], medium certainty)
  - {name: east_office_desk_top, shape: rect, rect: [-5.45, -4.65, 2.027, 4.022], sonar_visible: false, blocks_robot: false, z: [0.598, 0.698]}   # certainty: high
  - {name: east_office_desk_legs, shape: squares, side: 0.055, centers: [[-5.4175, 2.0595], [-4.6825, 2.0595], [-5.4175, 3.9895], [-4.6825, 3.9895]], sonar_visible: true, blocks_robot: true, z: [0.0, 0.69]}   # certainty: high
  - {name: bill_seated_person_and_chair, shape: rect, rect: [-4.98, -4.14, 2.61, 3.24], sonar_visible: true, blocks_robot: true, z: [0.0, 1.27]}   # certainty: medium
  - {name: east_office_side_table_top, shape: rect, rect: [-2.025, -0.825, 0.421, 0.929], sonar_visible: false, blocks_robot: false, z: [0.748, 0.848]}   # certainty: high
  - {name: east_office_side_table_legs, shape: squares, side: 0.055, centers: [[-1.9925, 0.4535], [-1.9925, 0.8965], [-0.8575, 0.4535], [-0.8575, 0.8965]], sonar_visible: true, blocks_robot: true, z: [0.0, 0.84]}   # certainty: high
  - {name: east_office_plant, shape: circle, center: [-0.25, 0.65], radius: 0.15, sonar_visible: true, blocks_robot: true, z: [0.0, 1.105]}   # certainty: high (pot) / medium (foliage)
  - {name: east_office_plant_foliage, shape: circle, center: [-0.25, 0.65], radius: 0.3, sonar_visible: true, blocks_robot: false, z: [0.0, 1.105]}   # leaves at sonar height: a 0.3 m circle stands for the mesh (its bounding box is [-0.62, 0.164, 0.215, 1.001], medium certainty)
