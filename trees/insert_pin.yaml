# yaml-language-server: $schema=../docs/tree.schema.json
# Insert one production pin (BRIEF steps 4-10) with its recovery branches (lib/procedure.yaml).
# Run alone it first teaches the reference (a pin cannot be inserted without one).
pinsert_tree: 1
description: Teach, then acquire a pin, measure it, servo it over its hole and insert it to the detent.
include: [lib/procedure.yaml]
inputs:
  connector: {type: str, default: circular13}
  hole: {type: int, default: 1}
  pin_type: {type: str, default: silver_064}
  pin_length_min: {type: float, default: 10.0}
  pin_length_max: {type: float, default: 40.0}
root:
  sequence:
    - {subtree: teach_reference, autoremap: true}
    - {subtree: insert_pin, autoremap: true}  # 'occupied' keeps its default: no wire is in yet
