# Every hole of the 13-way circular connector (the benchmark job).
pinsert_job: 1
job: full13
description: A wire into every hole of the 13-way circular connector, back row first.
connector: circular13
pin: {type: silver_064, protrusion_mm: [10, 40]}
wires:
  - {wire: W06, hole: 6}
  - {wire: W13, hole: 13}
  - {wire: W02, hole: 2}
  - {wire: W07, hole: 7}
  - {wire: W12, hole: 12}
  - {wire: W03, hole: 3}
  - {wire: W01, hole: 1}
  - {wire: W05, hole: 5}
  - {wire: W08, hole: 8}
  - {wire: W11, hole: 11}
  - {wire: W04, hole: 4}
  - {wire: W09, hole: 9}
  - {wire: W10, hole: 10}
