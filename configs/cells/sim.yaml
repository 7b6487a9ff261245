# The default simulated cell: the brief's numbers (../shared/BRIEF.md), every one a setting.
# Units: mm, degrees, seconds (cell clock), newtons. Open it with
#   pinsert.hal.cellconfig.open_cell("configs/cells/sim.yaml", seed=N)
spec: 1
name: sim
description: simulated cell with the report's camera and the brief's default numbers
clock: sim                # simulated time: the runner advances it, nothing sleeps
tick_hz: 1000             # behaviour-tree ticks per second of cell time
safety:                   # bounds no configuration may go past (docs/formats.md, "cell")
  force_limit_n: 10.0     # the force the cell must never exceed, N (the watchdog trips at 85 % of it)
  sensor_range_n: 20.0    # the fingertip force sensors' range, both gauges together, N
  hardware_rating_n: 25.0 # the most force the fingers, platform and fixture are rated for, N
  trip_fraction: 0.85     # the force watchdog stops all motion at this fraction of force_limit_n
  min_watchdog_hz: 100    # the watchdog runs once per tick: tick_hz may not be lower, Hz
  max_device_timeout_s: 1.0  # no device's communication timeout may be longer, s
  surface_zone_mm: 5.0    # near a surface (this close to it), approaches are capped, mm:
  surface_speed_mm_s: 30  #   at this ceiling, mm/s, and lower where the cell could not stop in time:
  contact_stiffness_n_per_mm: 25   # the stiffest contact a pin may meet, N/mm
  stop_latency_s: 0.005   #   the longest a stop command takes to act, s
  stop_decel_mm_s2: 2000  #   the weakest braking of any axis, mm/s^2
options:                  # free-form settings the skills read
  led_protrusion_mm: 20.0 # the LED pin tool's protrusion from the fingertips (a tool dimension), mm
  led_radius_mm: 0.8      # radius of the LED sphere on the LED pin's end (a tool dimension), mm
  surface_height_tolerance_mm: 2.0   # how far the face may lie from the fixture's nominal height, mm
stations:                 # the cell's taught robot positions (robot = world coordinates), mm
  fixture: [0, 12, 0]     # nominal connector face centre (the real pose is uncertain around it)
  feeder: [60, 40, -30]   # where the fingers close to pick a production pin
  led_rest: [-60, 40, -30]  # where the LED pin rests
  safe_height: 60         # travel height for gross moves
devices:
  robot: sim://robot
  wrist: sim://wrist
  platform: sim://platform
  gripper: sim://gripper
  force1: sim://force1
  force2: sim://force2
  front_light: sim://front_light
  back_light: sim://back_light
  camera: sim://camera
  stations: sim://stations
backends:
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
