# Users' shapes (beyond the paper): three agents each get one quadrant, the fourth is free
# (entire): the free agent should work the open quadrant. 16 cases: open quadrant q and free
# agent f; the three instructed agents take the other quadrants in increasing order.
name: three_quadrants
cases:
  - name: open0_free0
    dcs: [entire, quad1, quad2, quad3]
  - name: open0_free1
    dcs: [quad1, entire, quad2, quad3]
  - name: open0_free2
    dcs: [quad1, quad2, entire, quad3]
  - name: open0_free3
    dcs: [quad1, quad2, quad3, entire]
  - name: open1_free0
    dcs: [entire, quad0, quad2, quad3]
  - name: open1_free1
    dcs: [quad0, entire, quad2, quad3]
  - name: open1_free2
    dcs: [quad0, quad2, entire, quad3]
  - name: open1_free3
    dcs: [quad0, quad2, quad3, entire]
  - name: open2_free0
    dcs: [entire, quad0, quad1, quad3]
  - name: open2_free1
    dcs: [quad0, entire, quad1, quad3]
  - name: open2_free2
    dcs: [quad0, quad1, entire, quad3]
  - name: open2_free3
    dcs: [quad0, quad1, quad3, entire]
  - name: open3_free0
    dcs: [entire, quad0, quad1, quad2]
  - name: open3_free1
    dcs: [quad0, entire, quad1, quad2]
  - name: open3_free2
    dcs: [quad0, quad1, entire, quad2]
  - name: open3_free3
    dcs: [quad0, quad1, quad2, entire]
