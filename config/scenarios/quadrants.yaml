# Users' shapes (beyond the paper): every agent one quadrant (quad0 lower left, quad1 lower
# right, quad2 upper left, quad3 upper right), in the four rotations.
name: quadrants
cases:
  - name: rot0
    dcs: [quad0, quad1, quad2, quad3]
  - name: rot1
    dcs: [quad1, quad2, quad3, quad0]
  - name: rot2
    dcs: [quad2, quad3, quad0, quad1]
  - name: rot3
    dcs: [quad3, quad0, quad1, quad2]
