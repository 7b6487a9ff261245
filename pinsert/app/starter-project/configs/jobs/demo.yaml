# The job `pinsert run` runs when given no name (run from this folder, it finds this one first).
# Names are looked up on pinsert's search path: this project's folders, then PINSERT_PATH, then
# pinsert's own files.
pinsert_job: 1
job: demo
description: Two wires into this project's connector.
connector: my_connector           # configs/connectors/my_connector.yaml
tree: ../../trees/my_harness.yaml # relative to this file
pin: {type: silver_064, protrusion_mm: [10, 40]}
wires:
  - {wire: W1, hole: 1}
  - {wire: W2, hole: 6}
