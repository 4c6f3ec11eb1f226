# An example facility for docs/FLEET.md: a 20 m x 12 m floor drawn at 0.05 m per pixel
# (400 x 240 px, nav2 map_server format): three offices along the top left, shelving racks
# in the lower right, an open hall with two pillars. At cell_size 0.5 it is a 40 x 24 game grid.
image: facility.pgm
mode: trinary
resolution: 0.05
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
