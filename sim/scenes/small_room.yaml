# A small test scene: one 6 x 4 m room with a box in the middle and a 0.77 m doorway in the
# north wall (as wide as the advRob doorways). Frame: world (x east, y north). Metres; degrees in
# keys ending in _deg. Format: sim/scenes/FORMAT.md.
#
# F0 is deliberately not the world frame (tests must not confuse them): origin at the room's
# south-east inner corner, x0 along the east wall towards the north, y0 along the south wall
# towards the west, so the room lies in F0's positive quadrant [0, 4] x [0, 6].
name: small_room
description: One 6 x 4 m room with a 0.6 m box and a 0.77 m doorway in the north wall.
bounds: [-1.0, 7.0, -1.0, 6.5]
f0_world:
  origin: [6.0, 0.0]
  x_axis: [0.0, 1.0]
  y_axis: [-1.0, 0.0]
start_world: {x: 1.0, y: 2.0, yaw_deg: 0.0}
goals_f0:
  - {name: past_box, x: 2.0, y: 1.0, yaw_deg: -90.0}        # world (5.0, 2.0, 0 deg): needs avoiding the box
  - {name: south_west, x: 1.0, y: 5.0, yaw_deg: 0.0}        # world (1.0, 1.0, 90 deg)
  - {name: north_east, x: 3.2, y: 1.0, yaw_deg: 90.0}       # world (5.0, 3.2, 180 deg)
  - {name: south_middle, x: 0.9, y: 3.0, yaw_deg: -90.0}    # world (3.0, 0.9, 0 deg): south of the box
  - {name: east_up, x: 3.0, y: 1.0, yaw_deg: 0.0}           # world (5.0, 3.0, 90 deg)
  - {name: before_door, x: 3.0, y: 1.615, yaw_deg: 0.0}     # world (4.385, 3.0, 90 deg)
  - {name: outside_north, x: 5.2, y: 1.615, yaw_deg: 0.0}   # world (4.385, 5.2, 90 deg): through the doorway
missions:
  - name: corners
    description: goals that need no obstacle avoidance
    steps: [south_middle, east_up]
rooms:
  - {name: room, rect: [0.0, 6.0, 0.0, 4.0]}
walls:
  - {name: south, rect: [-0.15, 6.15, -0.15, 0.0]}
  - {name: west, rect: [-0.15, 0.0, 0.0, 4.15]}
  - {name: east, rect: [6.0, 6.15, 0.0, 4.15]}
  - {name: north_w, rect: [0.0, 4.0, 4.0, 4.15]}
  - {name: north_e, rect: [4.77, 6.0, 4.0, 4.15]}
doorways:
  - {name: north_door, opening: [[4.0, 4.075], [4.77, 4.075]], depth: 0.15, state: open}
obstacles:
  - {name: box, shape: rect, rect: [2.7, 3.3, 1.7, 2.3]}
