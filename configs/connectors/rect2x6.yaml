# A 12-way rectangular connector: 2 rows of 6 at 2.54 mm pitch, rows 3.0 mm apart.
spec: 1
name: rect2x6
description: 12-way 2x6 rectangular connector, 2.54 mm pitch
shape: rect
size: [18.0, 10.0]    # width along u, depth along v, mm
height: 10.0
hole_diameter: 0.8
chamfer: 0.2
detent_depth: 8.0
mark: [-7.9, -3.3]    # key slot at the front-left corner
mark_size: [1.2, 0.8]
reference_touch: [0.0, 3.8]
holes:
  - [1, -6.35, 1.5]
  - [2, -3.81, 1.5]
  - [3, -1.27, 1.5]
  - [4, 1.27, 1.5]
  - [5, 3.81, 1.5]
  - [6, 6.35, 1.5]
  - [7, -6.35, -1.5]
  - [8, -3.81, -1.5]
  - [9, -1.27, -1.5]
  - [10, 1.27, -1.5]
  - [11, 3.81, -1.5]
  - [12, 6.35, -1.5]
