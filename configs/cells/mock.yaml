# The mocked cell: fakes of every device (pinsert.hal.mock), on a simulated clock.
# Readings and frames are whatever a test scripts (zero force, black frames by default);
# motion is timed, with the latencies and limits below.
spec: 1
name: mock
description: fakes of every device, for unit-testing skills and trees
clock: sim
tick_hz: 1000
safety: {force_limit_n: 10.0, sensor_range_n: 20.0, hardware_rating_n: 25.0}
stations: {fixture: [0, 0, 0], feeder: [60, 40, -40], led_rest: [-60, 40, -40], safe_height: 60}
devices:
  robot: mock://robot
  wrist: mock://wrist
  platform: mock://platform?radius=5
  gripper: mock://gripper?actuation_time=0.15
  force1: mock://force?sample_rate=1000
  force2: mock://force?sample_rate=1000
  front_light: mock://light?on=true
  back_light: mock://light
  camera: mock://camera?width=320&height=244&frame_rate=30
  stations: mock://stations?load_time=0.5&feed_time=0.2
backends:
  mock: {latency: 0.005}
