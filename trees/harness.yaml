# yaml-language-server: $schema=../docs/tree.schema.json
# A harness job: teach the reference once, then insert every wire of the job, each into
# its hole. A wire that cannot be inserted after its recovery branches is skipped and
# recorded; a detent felt at the wrong depth makes the reference suspect, and the cell
# re-teaches it before the next wire (the holes then partly hidden by wires are targeted
# at their predicted image positions).
pinsert_tree: 1
description: Teach once, then insert every wire of the job.
include: [lib/procedure.yaml]
inputs:
  connector: {type: str, default: circular13}
  wires: {type: list, default: [1]}
  pin_type: {type: str, default: silver_064}
  pin_length_min: {type: float, default: 10.0}
  pin_length_max: {type: float, default: 40.0}
root:
  name: Harness
  sequence:
    - {subtree: teach_reference, autoremap: true}
    - name: Every wire
      for_each: {items: "{wires}", item: "{hole}"}
      child:
        subtree: wire
        autoremap: true
        remap: {occupied: "{occupied}"}  # the wires inserted so far, kept from one wire to the next
