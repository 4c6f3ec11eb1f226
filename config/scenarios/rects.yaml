# Users' shapes (beyond the paper): axis-aligned rectangles {rect: [x0, y0, x1, y1]}
# (inclusive cells) and one agent free, as a manager would draw them on the 49 x 25 map.
name: rects
cases:
  - name: corners
    dcs: [{rect: [1, 1, 16, 9]}, {rect: [32, 15, 47, 23]}, {rect: [1, 15, 16, 23]}, entire]
  - name: strips
    dcs: [entire, {rect: [1, 1, 47, 6]}, {rect: [1, 18, 47, 23]}, {rect: [36, 1, 47, 23]}]
  - name: bands
    dcs: [{rect: [1, 1, 12, 23]}, entire, {rect: [13, 1, 24, 23]}, {rect: [25, 1, 36, 23]}]
  - name: small
    dcs: [{rect: [5, 5, 18, 12]}, {rect: [30, 3, 44, 11]}, entire, {rect: [22, 17, 40, 23]}]
