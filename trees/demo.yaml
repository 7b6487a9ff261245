# yaml-language-server: $schema=../docs/tree.schema.json
# The demo tree: generic skills only, so it runs anywhere, with no cell, on a simulated clock.
#   pinsert run trees/demo.yaml --no-cell            (or just `pinsert run` while no job exists)
#   pinsert run trees/demo.yaml --no-cell --set cycles=5
# It shows the parts of the tree format: tree inputs, a main subtree, a subtree used with
# remapped ports, repeat, guard, parallel, timeout and a fallback that recovers from it.
pinsert_tree: 1
description: Three guarded work cycles, then a step that times out and is recovered.

inputs:
  cycles: {type: int, default: 3, doc: how many work cycles to run}
  cycle_time: {type: float, default: 0.2, doc: seconds of clock time one cycle works}

main: demo

subtrees:
  demo:
    ports:
      cycles: {type: int}
      cycle_time: {type: float}
    root:
      sequence:
        - skill: log_message
          name: Start
          params: {message: "demo: starting"}
        - skill: set_value
          name: Arm
          ports: {value: true, out: "{armed}"}
        - repeat: "{cycles}"
          name: Cycles
          child:
            subtree: cycle
            remap: {armed: "{armed}", seconds: "{cycle_time}", count: "{done}"}
        - fallback:
            - timeout: 0.05
              child: {skill: wait, name: Slow step, params: {seconds: 1.0}}
            - skill: log_message
              name: Recover
              params: {message: "the slow step timed out; recovered", level: warning}
          name: Slow step or recover
        - skill: check_value
          name: All cycles done?
          ports: {value: "{done}", expected: "{cycles}"}

  cycle:
    ports:
      armed: {type: bool, doc: the cycle runs only while this holds}
      seconds: {type: float, default: 0.1}
      count: {type: int, direction: out, doc: cycles completed so far}
    root:
      guard: {skill: check_value, name: "Armed?", ports: {value: "{armed}", expected: true}}
      child:
        sequence:
          - parallel:
              - {skill: wait, name: Work, params: {seconds: "{seconds}"}}
              - {skill: log_message, name: Report, params: {message: working}}
            policy: success_on_all
          - skill: count
            name: Count
            ports: {count: "{count}"}
