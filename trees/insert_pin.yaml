# Insert one production pin (BRIEF steps 4-10), with the recovery a real cell needs:
#  - the tip never reaches strip 1 -> the pin may be too dark: adjust the light and retry;
#    else it is shorter/longer than assumed or dropped: put it back and regrasp;
#  - no detent, or the force stop -> retract, re-servo once; the caller then skips the hole;
#  - occluded holes are targeted at their predicted image position (locate_holes gives both).
pinsert_tree: 1
description: Acquire a pin, measure it, servo it over its hole and insert it to the detent.
include: [teach_reference.yaml]
inputs:
  connector: {type: str, default: circular13}
  hole: {type: int, default: 1}
  pin_type: {type: str, default: default}
  pin_length_min: {type: float, default: 10.0}
  pin_length_max: {type: float, default: 40.0}
main: teach_and_insert
subtrees:
  # Standalone use: teach, then insert one pin.
  teach_and_insert:
    root:
      sequence:
        - subtree: teach_reference
          remap: {connector: "{connector}", holes: "{holes}", reference: "{reference}"}
        - subtree: insert_pin
          remap:
            connector: "{connector}"
            holes: "{holes}"
            reference: "{reference}"
            hole: "{hole}"
            pin_type: "{pin_type}"
            pin_length_min: "{pin_length_min}"
            pin_length_max: "{pin_length_max}"
            peak_force: "{peak_force}"
            detent_depth: "{detent_depth}"

  insert_pin:
    ports:
      connector: {type: str, direction: in}
      holes: {type: any, direction: in}
      reference: {type: any, direction: in}
      hole: {type: int, direction: in}
      pin_type: {type: str, direction: in}
      pin_length_min: {type: float, direction: in}
      pin_length_max: {type: float, direction: in}
      peak_force: {type: float, direction: out}
      detent_depth: {type: float, direction: out}
    root:
      name: Insert pin
      sequence:
        - name: Acquire
          retry: 1
          child:
            name: Acquire or put back
            fallback:
              - subtree: acquire
                remap: {pin_type: "{pin_type}", grasp: "{grasp}"}
              - name: Put it back
                sequence:
                  - skill: retract
                  - skill: return_pin
                    params: {which: production}
                  - skill: fail
                    params: {message: "grasp failed; regrasping"}
        - name: Reach strip 1
          fallback:
            - subtree: to_strip1
              remap: &strip1
                reference: "{reference}"
                grasp: "{grasp}"
                pin_length_min: "{pin_length_min}"
                pin_length_max: "{pin_length_max}"
            - name: Pin too dark
              sequence:
                - skill: adjust_lighting
                - subtree: to_strip1
                  remap: *strip1
            - name: Regrasp
              sequence:
                - skill: retract
                - skill: return_pin
                  params: {which: production}
                - subtree: acquire
                  remap: {pin_type: "{pin_type}", grasp: "{grasp}"}
                - subtree: to_strip1
                  remap: *strip1
        - name: Over the hole and in
          fallback:
            - subtree: over_hole_and_in
              remap: &in
                reference: "{reference}"
                holes: "{holes}"
                hole: "{hole}"
                peak_force: "{peak_force}"
                detent_depth: "{detent_depth}"
            - name: Re-servo once
              sequence:
                - skill: retract
                - subtree: to_strip1
                  remap: *strip1
                - subtree: over_hole_and_in
                  remap: *in
        - skill: release_pin

  acquire:
    ports:
      pin_type: {type: str, direction: in}
      grasp: {type: any, direction: out}
    root:
      sequence:
        - skill: acquire_pin
          params: {which: production}
          ports: {pin_type: "{pin_type}"}
        - skill: measure_orientation
          params: {which: production}
          ports: {grasp: "{grasp}"}

  to_strip1:
    ports:
      reference: {type: any, direction: in}
      grasp: {type: any, direction: in}
      pin_length_min: {type: float, direction: in}
      pin_length_max: {type: float, direction: in}
    root:
      sequence:
        - skill: move_above_reference
          ports: {reference: "{reference}", grasp: "{grasp}", pin_length_max: "{pin_length_max}"}
        - skill: descend_to_strip
          ports:
            reference: "{reference}"
            pin_length_min: "{pin_length_min}"
            pin_length_max: "{pin_length_max}"
            strip1: "{strip1}"

  over_hole_and_in:
    ports:
      reference: {type: any, direction: in}
      holes: {type: any, direction: in}
      hole: {type: int, direction: in}
      peak_force: {type: float, direction: out}
      detent_depth: {type: float, direction: out}
    root:
      sequence:
        - skill: advance_to_strip
          ports: {reference: "{reference}", holes: "{holes}", hole: "{hole}", strip2: "{strip2}"}
        - skill: sidestep_to_hole
          ports: {reference: "{reference}", holes: "{holes}", hole: "{hole}", strip2: "{strip2}",
                  aligned: "{aligned}"}
        - skill: insert_to_detent
          ports: {reference: "{reference}", peak_force: "{peak_force}", detent_depth: "{detent_depth}"}
