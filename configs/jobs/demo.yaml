# The default job of `pinsert run`: three wires into the brief's 13-hole connector.
pinsert_job: 1
job: demo
description: Three wires into the 13-way circular connector.
connector: circular13
pin: {type: silver_064, protrusion_mm: [10, 40]}
wires:
  - {wire: W1, hole: 1}
  - {wire: W2, hole: 9}
  - {wire: W3, hole: 12}
