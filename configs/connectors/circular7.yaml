# A 7-way circular connector: 16 mm face, 1 centre + 6 on r = 5 mm.
spec: 1
name: circular7
description: 7-way circular connector
shape: circle
size: 16.0
height: 10.0
hole_diameter: 0.8
chamfer: 0.2
detent_depth: 7.0
mark: [0.0, -7.0]
mark_size: [1.4, 0.7]
reference_touch: [0.0, 7.0]
holes:
  - [1, 0.0, 0.0]
  - [2, -2.5, 4.3301]
  - [3, -5.0, 0.0]
  - [4, -2.5, -4.3301]
  - [5, 2.5, -4.3301]
  - [6, 5.0, 0.0]
  - [7, 2.5, 4.3301]
