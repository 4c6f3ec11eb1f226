# The team of the walk-through in docs/FLEET.md on config/examples/facility.yaml at 0.5 m cells
# (a 40 x 24 grid): robot_a (agent 0) works the offices, robot_b (agent 1) the racks, robot_c
# (agent 2) is free and should cover what the others leave open. The offices' DC takes in the
# strip of hall in front of their doors: with the DC guard (on by default) an instructed robot
# never leaves its DC, and the offices connect only through the hall.
# A DC is a named area (entire, left, right, lower, upper, lower_left, ..., none), a rectangle
# of game cells {rect: [x0, y0, x1, y1]} (inclusive) or an image {image: area.yaml}.
name: team
cases:
  - name: offices_racks_free
    dcs: [{rect: [0, 13, 18, 23]}, {rect: [21, 0, 39, 16]}, entire]
