# yaml-language-server: $schema=../docs/tree.schema.json
# Teach the cell where the connector is: place it, find its holes under the back light,
# and touch its face with the LED pin to self-teach reference point 1 (BRIEF steps 1-3).
pinsert_tree: 1
description: Place the connector, locate its holes, and self-teach the reference point with the LED pin.
include: [lib/procedure.yaml]
inputs:
  connector: {type: str, default: circular13}
root: {subtree: teach_reference, autoremap: true}
