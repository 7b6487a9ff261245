# yaml-language-server: $schema=../../docs/tree.schema.json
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
#
# Wiring: `autoremap: true` wires each port of a node that is not listed to the key of the
# port's own name, so only the ports wired to another name are written out (a subtree port
# with a default keeps it unless listed). The ports carry the procedure's own types
# (HoleAnalysis, Reference, GraspInfo, ServoPoint), checked across every subtree.
pinsert_tree: 1
description: Subtrees of the insertion procedure.
subtrees:
  teach_reference:
    ports:
      connector: {type: str, direction: in}
      holes: {type: HoleAnalysis, direction: out}
      reference: {type: Reference, direction: out}
    root:
      name: Place and teach
      sequence:
        - {skill: place_connector, autoremap: true}
        - {subtree: teach, autoremap: true}

  # Locate the holes and touch the face with the LED pin; also the re-teach branch.
  teach:
    ports:
      connector: {type: str, direction: in}
      holes: {type: HoleAnalysis, direction: out}
      reference: {type: Reference, direction: out}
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
            autoremap: true
            ports: {previous: "{holes}"}
        - name: LED touch
          fallback:
            - {subtree: led_touch, autoremap: true}
            # a failed touch: put the LED pin back and try once more from the start
            - name: Touch again
              sequence:
                - skill: retract
                - skill: return_pin
                  params: {which: led}
                - {subtree: led_touch, autoremap: true}

  led_touch:
    ports:
      connector: {type: str, direction: in}
      reference: {type: Reference, direction: out}
    root:
      name: Touch with the LED pin
      sequence:
        - skill: acquire_pin
          params: {which: led}
        - skill: measure_orientation
          params: {which: led}
          ports: {grasp: "{led_grasp}"}
        - skill: led_touch
          autoremap: true
          ports: {grasp: "{led_grasp}"}
        - skill: return_pin
          params: {which: led}

  insert_pin:
    ports:
      connector: {type: str, direction: in}
      holes: {type: HoleAnalysis, direction: in}
      reference: {type: Reference, direction: in}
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
              - {subtree: acquire, autoremap: true}
              - name: Put it back
                sequence:
                  - skill: retract
                  - skill: return_pin
                    params: {which: production}
                  - skill: fail
                    params: {message: "grasp failed; regrasping"}
        - name: Reach strip 1
          fallback:
            - {subtree: to_strip1, autoremap: true}
            - name: Pin too dark
              sequence:
                - skill: adjust_lighting
                - {subtree: to_strip1, autoremap: true}
            - name: Regrasp
              sequence:
                - skill: retract
                - skill: return_pin
                  params: {which: production}
                - {subtree: acquire, autoremap: true}
                - {subtree: to_strip1, autoremap: true}
        # A bent pin's tip lies off the body's line the beams measured: measured on strip 1, above
        # the reference point (clear of every hole). Within what the hole can capture the tip is
        # aimed (the wrist moves it over the reference, strip 1 is servoed again); beyond it the
        # pin goes into the reject bin and another is acquired. After 3 rejected pins the wire
        # fails: "bent pin".
        - name: Straight enough
          retry: 2
          child:
            name: Aim the tip or reject the pin
            fallback:
              - name: Aim the tip
                sequence:
                  - {skill: check_bend, autoremap: true}
                  - {skill: descend_to_strip, autoremap: true}
              - name: Reject it, acquire another
                sequence:
                  - skill: retract
                  - skill: reject_pin
                  - {subtree: acquire, autoremap: true}
                  - {subtree: to_strip1, autoremap: true}
                  - skill: fail
                    params: {message: "bent pin: rejected into the bin, another acquired"}
        - name: Over the hole and in
          fallback:
            - {subtree: over_hole_and_in, autoremap: true}
            - name: Re-servo once
              sequence:
                - skill: retract
                - {subtree: to_strip1, autoremap: true, remap: {grasp: "{aimed_grasp}"}}
                - {subtree: over_hole_and_in, autoremap: true}
        - skill: release_pin

  acquire:
    ports:
      pin_type: {type: str, direction: in}
      grasp: {type: GraspInfo, direction: out}
    root:
      sequence:
        - {skill: acquire_pin, params: {which: production}, autoremap: true}
        - {skill: measure_orientation, params: {which: production}, autoremap: true}

  to_strip1:
    ports:
      reference: {type: Reference, direction: in}
      holes: {type: HoleAnalysis, direction: in}
      occupied: {type: list, direction: in}
      grasp: {type: GraspInfo, direction: in}
      pin_length_min: {type: float, direction: in}
      pin_length_max: {type: float, direction: in}
      strip1: {type: ServoPoint, direction: out}
      descent_dx: {type: float, direction: out}
    root:
      sequence:
        - {skill: move_above_reference, autoremap: true}
        - {skill: descend_to_strip, autoremap: true}

  over_hole_and_in:
    ports:
      reference: {type: Reference, direction: in}
      holes: {type: HoleAnalysis, direction: in}
      hole: {type: int, direction: in}
      strip1: {type: ServoPoint, direction: in}
      peak_force: {type: float, direction: out}
      detent_depth: {type: float, direction: out}
    root:
      sequence:
        - {skill: advance_to_strip, autoremap: true}
        - {skill: sidestep_to_hole, autoremap: true}
        # checks first that the hole is still the one the job names (hole_identity_problem)
        - {skill: insert_to_detent, autoremap: true, ports: {holes: "{holes}", hole: "{hole}"}}

  wire:
    ports:
      connector: {type: str, direction: in}
      holes: {type: HoleAnalysis, direction: inout}
      reference: {type: Reference, direction: inout}
      hole: {type: int, direction: in}
      pin_type: {type: str, direction: in}
      pin_length_min: {type: float, direction: in}
      pin_length_max: {type: float, direction: in}
      occupied: {type: list, direction: inout, default: []}
    root:
      name: Wire
      sequence:
        - {skill: begin_wire, autoremap: true}
        - name: Insert or skip
          fallback:
            - name: Insert
              sequence:
                - subtree: insert_pin
                  autoremap: true
                  remap: {occupied: "{occupied}"}  # a port with a default is never autoremapped
                - skill: record_inserted
                  autoremap: true
                  ports: {now_occupied: "{occupied}"}
            - name: Skip
              sequence:
                - skill: skip_hole
                - skill: retract
                - skill: return_pin
                  params: {which: production}
        - name: Reference still good
          fallback:
            - {skill: check_detent_depth, autoremap: true}
            - {subtree: teach, autoremap: true}
