# yaml-language-server: $schema=../docs/tree.schema.json
# A harness job: teach the reference once, then insert every wire of the job, each into
# its hole. A wire that cannot be inserted after its recovery branches is skipped and
# recorded; a detent felt at the wrong depth makes the reference suspect, and the cell
# re-teaches it before the next wire (the holes then partly hidden by wires are targeted
# at their predicted image positions).
#
# A resumed job (pinsert run JOB --resume DIR) sets `carried_over` when it has put the stopped
# run's reference and hole analysis on the blackboard (checked against the camera first): the
# teach is skipped. `held` names a pin left in the fingers by the stop (a crash, a signal, a time
# limit, a fault), as the records' `fingers` event names it and the gripper shows it: it goes
# back first (the LED pin to its rest, a production pin into the reject bin: it went through a
# stop). A production pin still entering its hole is pushed home before the tree runs, never
# handed to the tree (pinsert.app.resume.settle).
pinsert_tree: 1
description: Teach once, then insert every wire of the job.
include: [lib/procedure.yaml]
inputs:
  connector: {type: str, default: circular13}
  wires: {type: list, default: [1]}
  pin_type: {type: str, default: silver_064}
  pin_length_min: {type: float, default: 10.0}
  pin_length_max: {type: float, default: 40.0}
  carried_over: {type: bool, default: false, doc: "the reference and holes are on the blackboard (a resume)"}
  held: {type: str, default: "", doc: "a pin left in the fingers: led or production (a resume)"}
root:
  name: Harness
  sequence:
    - name: Fingers empty
      fallback:
        - {skill: check_value, name: Nothing held, ports: {value: "{held}", expected: ""}}
        - name: LED pin back to its rest
          sequence:
            - {skill: check_value, ports: {value: "{held}", expected: led}}
            - skill: retract
            - {skill: return_pin, params: {which: led}}
        - name: Pin into the reject
          sequence:
            - {skill: check_value, ports: {value: "{held}", expected: production}}
            - skill: retract
            - skill: reject_pin
    - name: Teach unless carried over
      fallback:
        - {skill: check_value, name: Carried over, ports: {value: "{carried_over}", expected: true}}
        - {subtree: teach_reference, autoremap: true}
    - name: Every wire
      for_each: {items: "{wires}", item: "{hole}"}
      child:
        subtree: wire
        autoremap: true
        remap: {occupied: "{occupied}"}  # the wires inserted so far, kept from one wire to the next
