# The procedure's subtrees, shared by trees/teach_reference.yaml, trees/insert_pin.yaml and
# trees/harness.yaml (and by any tree of yours: `include: [lib/procedure.yaml]`).
#
# Recovery is written here, as tree structure, not in the skills:
#  - holes not located -> try once more;
#  - LED touch failed -> put the LED pin back, touch again;
#  - grasp failed (no beam cut: no pin) -> put it back, regrasp;
#  - the tip never reaches strip 1 -> the pin may be too dark: adjust the light and retry;
#    else it is shorter/longer than assumed or dropped: put it back and regrasp;
#  - no detent, or the force stop -> retract, re-servo once (the wire is skipped after that);
#  - occluded holes are targeted at their predicted image position (locate_holes gives both);
#  - a detent felt at the wrong depth -> the reference is suspect: re-teach it.
pinsert_tree: 1
description: Subtrees of the insertion procedure.
subtrees:
  teach_reference:
    ports:
      connector: {type: str, direction: in}
      holes: {type: any, direction: out}
      reference: {type: any, direction: out}
    root:
      name: Place and teach
      sequence:
        - skill: place_connector
          ports: {connector: "{connector}"}
        - subtree: teach
          remap: {connector: "{connector}", holes: "{holes}", reference: "{reference}"}

  # Locate the holes and touch the face with the LED pin; also the re-teach branch.
  teach:
    ports:
      connector: {type: str, direction: in}
      holes: {type: any, direction: out}
      reference: {type: any, direction: out}
    root:
      name: Teach
      sequence:
        - skill: set_light
          params: {light: front, lit: true}
        - skill: retract
        - name: Locate holes
          retry: 1
          child:
            skill: locate_holes
            ports: {connector: "{connector}", previous: "{holes}", holes: "{holes}"}
        - name: LED touch
          fallback:
            - subtree: led_touch
              remap: {connector: "{connector}", reference: "{reference}"}
            # a failed touch: put the LED pin back and try once more from the start
            - name: Touch again
              sequence:
                - skill: retract
                - skill: return_pin
                  params: {which: led}
                - subtree: led_touch
                  remap: {connector: "{connector}", reference: "{reference}"}

  led_touch:
    ports:
      connector: {type: str, direction: in}
      reference: {type: any, direction: out}
    root:
      name: Touch with the LED pin
      sequence:
        - skill: acquire_pin
          params: {which: led}
        - skill: measure_orientation
          params: {which: led}
          ports: {grasp: "{led_grasp}"}
        - skill: led_touch
          ports: {connector: "{connector}", grasp: "{led_grasp}", reference: "{reference}"}
        - skill: return_pin
          params: {which: led}

  insert_pin:
    ports:
      connector: {type: str, direction: in}
      holes: {type: any, direction: in}
      reference: {type: any, direction: in}
      hole: {type: int, direction: in}
      pin_type: {type: str, direction: in}
      pin_length_min: {type: float, direction: in}
      pin_length_max: {type: float, direction: in}
      occupied: {type: list, direction: in, default: []}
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
                holes: "{holes}"
                occupied: "{occupied}"
                grasp: "{grasp}"
                pin_length_min: "{pin_length_min}"
                pin_length_max: "{pin_length_max}"
                strip1: "{strip1}"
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
                strip1: "{strip1}"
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
      holes: {type: any, direction: in}
      occupied: {type: list, direction: in}
      grasp: {type: any, direction: in}
      pin_length_min: {type: float, direction: in}
      pin_length_max: {type: float, direction: in}
      strip1: {type: any, direction: out}
    root:
      sequence:
        - skill: move_above_reference
          ports: {reference: "{reference}", grasp: "{grasp}", pin_length_max: "{pin_length_max}",
                  holes: "{holes}", occupied: "{occupied}", descent_dx: "{descent_dx}"}
        - skill: descend_to_strip
          ports:
            reference: "{reference}"
            pin_length_min: "{pin_length_min}"
            pin_length_max: "{pin_length_max}"
            descent_dx: "{descent_dx}"
            strip1: "{strip1}"

  over_hole_and_in:
    ports:
      reference: {type: any, direction: in}
      holes: {type: any, direction: in}
      hole: {type: int, direction: in}
      strip1: {type: any, direction: in}
      peak_force: {type: float, direction: out}
      detent_depth: {type: float, direction: out}
    root:
      sequence:
        - skill: advance_to_strip
          ports: {reference: "{reference}", holes: "{holes}", hole: "{hole}", strip1: "{strip1}",
                  strip2: "{strip2}"}
        - skill: sidestep_to_hole
          ports: {reference: "{reference}", holes: "{holes}", hole: "{hole}", strip2: "{strip2}",
                  strip1: "{strip1}", aligned: "{aligned}"}
        - skill: insert_to_detent
          ports: {reference: "{reference}", peak_force: "{peak_force}", detent_depth: "{detent_depth}"}

  wire:
    ports:
      connector: {type: str, direction: in}
      holes: {type: any, direction: inout}
      reference: {type: any, direction: inout}
      hole: {type: int, direction: in}
      pin_type: {type: str, direction: in}
      pin_length_min: {type: float, direction: in}
      pin_length_max: {type: float, direction: in}
      occupied: {type: list, direction: inout, default: []}
    root:
      name: Wire
      sequence:
        - skill: begin_wire
          ports: {hole: "{hole}"}
        - name: Insert or skip
          fallback:
            - name: Insert
              sequence:
                - subtree: insert_pin
                  remap:
                    connector: "{connector}"
                    holes: "{holes}"
                    reference: "{reference}"
                    hole: "{hole}"
                    pin_type: "{pin_type}"
                    pin_length_min: "{pin_length_min}"
                    pin_length_max: "{pin_length_max}"
                    occupied: "{occupied}"
                    peak_force: "{peak_force}"
                    detent_depth: "{detent_depth}"
                - skill: record_inserted
                  ports: {peak_force: "{peak_force}", hole: "{hole}", occupied: "{occupied}",
                          now_occupied: "{occupied}"}
            - name: Skip
              sequence:
                - skill: skip_hole
                - skill: retract
                - skill: return_pin
                  params: {which: production}
        - name: Reference still good
          fallback:
            - skill: check_detent_depth
              ports: {connector: "{connector}", detent_depth: "{detent_depth}"}
            - subtree: teach
              remap: {connector: "{connector}", holes: "{holes}", reference: "{reference}"}
