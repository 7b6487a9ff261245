# The brief's connector: 25 mm face, 13 holes of 0.8 mm (1 centre, 4 on r = 5 mm, 8 on r = 9.5 mm).
spec: 1
name: circular13
description: 13-way circular connector of the report
shape: circle
size: 25.0            # face diameter, mm
height: 12.0          # face above the fixture, mm
hole_diameter: 0.8
chamfer: 0.2          # lead-in chamfer width at 45 degrees, mm
detent_depth: 8.0
mark: [0.0, -11.2]    # registration slot at the front rim, (u, v) mm
mark_size: [1.6, 0.8]
reference_touch: [0.0, 11.2]   # where the LED pin touches: the back rim, behind every hole
holes:                # [number, u, v] in mm; +v points away from the camera
  - [1, 0.0, 0.0]
  - [2, 0.0, 5.0]
  - [3, -5.0, 0.0]
  - [4, 0.0, -5.0]
  - [5, 5.0, 0.0]
  - [6, -3.6355, 8.7769]
  - [7, -8.7769, 3.6355]
  - [8, -8.7769, -3.6355]
  - [9, -3.6355, -8.7769]
  - [10, 3.6355, -8.7769]
  - [11, 8.7769, -3.6355]
  - [12, 8.7769, 3.6355]
  - [13, 3.6355, 8.7769]
