# A user node kind in the graph: the Fig. 20 course (configs/paper/fig20_burst_loss.yaml) with
# a first-order low-pass filter (examples/lowpass.py, tau = 0.3 s) on the desired speeds,
# guidance.desired -> lowpass.desired -> controller.desired. The recording's /lowpass/desired
# is the smoothed /guidance/desired. Run it from the project folder (the kind is imported from
# the current directory):
#   cpsnav run configs/examples/lowpass_filter.yaml
# Collision-free over the 30 s (seed 1, in-process; clearance 0.217 m).
name: lowpass_filter
world:
  obstacles:
    - {kind: box, center: [2.5, 0.3], size: [0.5, 0.5], height: 0.8}
    - {kind: cylinder, center: [3.8, -1.15], radius: 0.25, height: 0.8}
robot:
  start: {x: 0.0, y: 0.0, theta: 0.0}
graph:
  nodes:  # listing nodes replaces the paper's five: all of them are listed
    sensor: {kind: sensor}
    guidance: {kind: guidance}
    lowpass:
      kind: "examples.lowpass:LowPass"  # runs at guidance.rate_hz
      params: {time_constant_s: 0.3}
    controller: {kind: controller}
    plant: {kind: plant}
    monitor: {kind: monitor}
  edges:  # the paper's graph with the filter spliced in; the two wireless links as in Fig. 20
    - {from: plant.pose, to: sensor.pose}
    - from: sensor.frame
      to: guidance.frame
      channel: {loss: []}
    - {from: guidance.desired, to: lowpass.desired}
    - {from: lowpass.desired, to: controller.desired}
    - {from: plant.odom, to: controller.odom}
    - from: controller.cmd
      to: plant.cmd
      channel:
        loss: [{kind: outages, windows: [[4.0, 6.0], [17.0, 21.0]]}]
    - {from: plant.truth, to: monitor.truth}
    - {from: controller.reference, to: monitor.reference}
run:
  duration_s: 30.0
  seed: 1
  mode: lockstep
  transport: zenoh
