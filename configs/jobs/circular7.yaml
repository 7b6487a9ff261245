pinsert_job: 1
job: circular7
description: Three wires into the 7-way circular connector.
connector: circular7
pin: {type: silver_064, protrusion_mm: [10, 40]}
wires:
  - {wire: C1, hole: 1}
  - {wire: C2, hole: 2}
  - {wire: C5, hole: 5}
