# A tiny 9 x 7 map for tests and smoke runs: one pillar in the middle.
# Rows are listed top (y = 6) to bottom (y = 0); '#' wall, '.' object cell, '_' free, no objects.
name: tiny
start_cells:
  - [2, 3]
  - [6, 3]
  - [4, 1]
  - [4, 5]
rows:
  - '#########'
  - '#.......#'
  - '#.......#'
  - '#...#...#'
  - '#.......#'
  - '#.......#'
  - '#########'
