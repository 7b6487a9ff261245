# The simulated cell behind the real drivers: motion and I/O over GRBL on pseudo-terminals,
# fingertip forces over CAN (python-can's virtual bus) decoded with the shipped DBC; the
# camera and the stations stay simulated. The emulators are started by the backends
# (backends.grbl.emulators, backends.canforce.emulator) and bound to the same simulated
# world as sim://camera, stepped in lock-step with the simulated clock (docs/drivers.md).
# Open it with pinsert.hal.cellconfig.open_cell("configs/cells/sim-over-drivers.yaml", seed=N)
spec: 1
name: sim-over-drivers
description: the simulated cell (sim.yaml's world) behind the GRBL, CAN and camera drivers
clock: sim
tick_hz: 1000
safety: {force_limit_n: 10.0, sensor_range_n: 20.0, hardware_rating_n: 25.0}   # the rest as defaulted (docs/formats.md)
stations:
  fixture: [0, 12, 0]
  feeder: [60, 40, -30]
  led_rest: [-60, 40, -30]
  safe_height: 60
devices:
  # one GRBL controller for the robot's gantry, one for the end effector
  robot: grbl://emulator/robot?map=x:X,y:Y,z:Z
  wrist: grbl://emulator/effector?map=x:X,z:Z
  platform: grbl://emulator/effector?axis=Y&beams=P,Z&radius=8   # probe; Z limit ($21=0, $22=0)
  gripper: grbl://emulator/effector?output=flood&settle=0.06
  front_light: grbl://emulator/effector?output=spindle
  back_light: grbl://emulator/robot?output=flood   # a default build has no mist (M7): the gantry's flood
  force1: canforce://virtual/sim-over-drivers?sensor=1
  force2: canforce://virtual/sim-over-drivers?sensor=2
  camera: sim://camera
  stations: sim://stations
backends:
  grbl:
    emulators:
      robot:
        axes: {X: robot.x, Y: robot.y, Z: robot.z}
        outputs: {flood: back_light}
      effector:
        axes: {X: wrist.x, Z: wrist.z, Y: platform}     # the platform's stepper on Y, in degrees
        pins: {P: beam1, Z: beam2}    # the beams on the probe and the Z limit input: neither can stop GRBL
        outputs: {flood: gripper, spindle: front_light}
  canforce:
    emulator: {world: true}
  # the simulated world: sim.yaml's, unchanged
  sim:
    step: 0.001             # physics and force-sample period, s (1 kHz)
    feed_time: 0.2          # feeder: seconds from present_pin() to a pin waiting
    connectors_dir: ../connectors   # connector layouts, relative to this file
    robot:                  # gross moves; the robot's position is the platform centre (wrist at 0)
      x: {max_speed: 200, accel: 2000, limits: [-200, 200], command_latency: 0.004, stop_latency: 0.004}
      y: {max_speed: 50, accel: 2000, limits: [-50, 200], command_latency: 0.004, stop_latency: 0.004}
      z: {max_speed: 200, accel: 2000, limits: [-200, 200], command_latency: 0.004, stop_latency: 0.004}
    wrist:                  # lead screws: mm/s, mm/s^2, travel mm, latencies s
      x: {max_speed: 20, accel: 500, limits: [-30, 30], command_latency: 0.004, stop_latency: 0.004}
      z: {max_speed: 20, accel: 500, limits: [-30, 30], command_latency: 0.004, stop_latency: 0.004}
    platform:               # stepper: deg/s, deg/s^2, deg; beams on the rim at +-90 deg
      max_speed: 180
      accel: 3600
      limits: [-720, 720]
      command_latency: 0.004
      stop_latency: 0.004
      radius: 8.0           # rim radius R of the beam points, mm
    gripper:
      close_time: 0.05      # pneumatic fingers close in 50 ms
      open_time: 0.05       # and open in 50 ms
      pick_radius: 1.5      # fingers grasp when closed within this distance of a station, mm
    fixture:
      position_error: 1.0   # face centre error in xw and zw: uniform +-1 mm
      rotation_error: 15.0  # rotation about yw: uniform +-15 deg
      height_error: 2.0     # surface height: uniform +-2 mm
      load_time: 1.0        # load_connector(): LOADING for 1 s, then LOADED
      plate_depth: 12.0     # empty fixture plate below the nominal face, mm
    pin_types:              # what the feeder presents: finish, diameter mm, protrusion range mm
      silver_064: {finish: silver, diameter: 0.64, protrusion: [10, 40]}
      gold_064: {finish: gold, diameter: 0.64, protrusion: [10, 40]}
    led_pin:
      diameter: 1.5         # wider than a hole (0.8 + chamfers): it always meets the face
      length: 20.0          # fixed protrusion, mm
      offset: 0.3           # grasp offset uniform +-0.3 mm
      angle: 2.0            # grasp angle uniform +-2 deg
    force:
      sample_rate: 1000     # informational: samples come every `step`
      noise: 0.05           # per gauge, N standard deviation
      offset: 0.02          # each gauge's fixed offset ~ N(0, 0.02) N
      timeout: 0.01         # latest() raises DeviceTimeout when the newest sample is older, s
      history: 10.0         # seconds of samples kept per gauge
      detent_peak: [3.0, 6.0]        # each pin's detent peak, uniform, N
      detent_drop: [0.5, 0.7]        # fraction the force drops after the peak (>= 40 %)
      drop_width: 0.15               # ... within this depth, mm (< 0.3)
      friction_at_detent: [0.8, 1.5] # friction just before the detent's rise, N
      rise_width: 0.6                # depth over which the detent's rise builds, mm
      after_detent: 0.3              # informational: the low level lasts to the hard stop
      hard_stop: 1.0                 # hard stop this far below the detent, mm
      hard_stiffness: 200.0          # N/mm beyond the hard stop
      face_stiffness: 20.0           # N/mm when a pin (or the LED pin) meets the face
      compliance: 0.05               # fingertip compliance added to the capture radius, mm
      grasp_friction_limit: 12.0     # above this force the pin slips back in the grasp, N
    camera:                 # optics of pinsert.hal.sim.optics.CameraModel, and timing
      focal_length: 75.0    # mm
      extender: 10.0        # mm: q = 85 mm, p = 637.5 mm (thin lens), m = 0.1333
      elevation: 30.0       # principal ray 30 deg below horizontal
      resolution: [320, 244]
      pixel_pitch: 0.012    # mm (12 um): about 0.09 mm per pixel at the connector
      frame_rate: 30.0      # frames per second; a frame is available one period after exposure
      timeout: 0.1          # latest() raises DeviceTimeout when the newest frame is older, s
      exposure: 1.0         # initial relative exposure
      gain: 1.0             # initial relative gain
      # target: defaults to stations.fixture (the principal ray hits the nominal face centre)
    lights:
      front: {lit: true, level: 1.0, elevation: 10.0, azimuth: 0.0}  # 10 deg above horizontal, camera side
      back: {lit: false, level: 1.0}
    render: {}              # options of pinsert.hal.sim.render.Renderer
    faults: []              # e.g. [{kind: dropped_frames, start: 2.0, duration: 0.5}]; see hal/sim/faults.py
