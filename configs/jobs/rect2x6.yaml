pinsert_job: 1
job: rect2x6
description: Four wires into the 2x6 rectangular connector.
connector: rect2x6
pin: {type: gold_064, protrusion_mm: [10, 40]}
wires:
  - {wire: A1, hole: 1}
  - {wire: A6, hole: 6}
  - {wire: B3, hole: 9}
  - {wire: B6, hole: 12}
