# Paper Section VII, case 3 (Fig. 15): the switching SMC (35) tracking a circle,
# v_d = 2 m/s, w_d = 1 rad/s, as a process graph.
# Set-up: robot q(0) = [3, -3, -1], the reference (24) from the origin with heading 0
# (ours: the paper does not say), k1 = 5, k2 = 2, no actuator limits, 20 s. The
# continuous-time reproduction (`cpsnav paper sim`) takes it from these four files.
# The guidance is scripted (it ignores the depth frames); the controller samples at 100 Hz
# and the plant at 1 kHz, so the loop is close to the paper's continuous one. No loss.
name: section7_circle
robot:
  start: {x: 3.0, y: -3.0, theta: -1.0}
  plant_rate_hz: 1000.0
  limits: {enabled: false}
sensor: {width: 128, height: 106, fx: 91.37, fy: 91.37, cx: 63.72, cy: 51.35}
guidance:
  script: {kind: constant, v_d: 2.0, w_d: 1.0}
controller:
  k1: 5.0
  k2: 2.0
  rate_hz: 100.0
  reference_start: {x: 0.0, y: 0.0, theta: 0.0}
run:
  duration_s: 20.0
  seed: 1
  mode: lockstep
  transport: zenoh
