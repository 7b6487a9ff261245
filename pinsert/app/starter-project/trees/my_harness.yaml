# yaml-language-server: $schema=../tree.schema.json
# This cell's harness tree: teach the reference once, then insert every wire of the job.
# The subtrees (teach_reference, wire, ...) come from pinsert's library, installed with pinsert.
pinsert_tree: 1
description: Teach once, then insert every wire of the job.
# An include is found beside this file, else in trees/ of the search path: this project has no
# trees/lib/, so lib/procedure.yaml is the library installed with pinsert.
include: [lib/procedure.yaml]
inputs:
  connector: {type: str, default: my_connector}
  wires: {type: list, default: [1]}
  pin_type: {type: str, default: silver_064}
  pin_length_min: {type: float, default: 10.0}
  pin_length_max: {type: float, default: 40.0}
root:
  name: Harness
  sequence:
    - skill: log_message
      params: {message: my cell starts its job}
    - {subtree: teach_reference, autoremap: true}     # ports wired to the keys of their own names
    - name: Every wire
      for_each: {items: "{wires}", item: "{hole}"}
      child:
        subtree: wire
        autoremap: true
        remap: {occupied: "{occupied}"}  # the wires inserted so far, kept from one wire to the next
