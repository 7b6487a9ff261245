# Teach the cell where the connector is: place it, find its holes under the back light,
# and touch its face with the LED pin to self-teach reference point 1 (BRIEF steps 1-3).
pinsert_tree: 1
description: Place the connector, locate its holes, and self-teach the reference point with the LED pin.
inputs:
  connector: {type: str, default: circular13}
main: teach_reference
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
        - skill: retract
        - name: Locate holes
          retry: 1
          child:
            skill: locate_holes
            ports: {connector: "{connector}", holes: "{holes}"}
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
