# Paper Fig. 20 (Section VIII-B, case 2): two obstacles, burst losses on the command link
# (controller -> plant) during 4-6 s and 17-21 s (NOTES.md "Timing in the paper's set-up"):
# every command sent in [4, 6) and [17, 21) is lost, the actuator holds the last delivered one
# (the paper's assumption: receiver hold; `receiver: {kind: hold_then_zero, timeout_s: 0.6}` on
# that edge would be the P3-DX driver's watchdog). The monitor judges exactly two loss holds,
# 2.1 s and 4.1 s (Fig. 20 f-g; README, "The monitor"). The depth link is wireless but
# lossless here.
# Course: as fig18_no_loss.yaml; the avoidance manoeuvres (about 6.4-7.4 s, 13.5-14.3 s) fall
# outside the bursts, so each hold happens on a straight stretch. Collision-free with
# `cpsnav run` (seed 1, both transports; clearance 0.180 m).
name: fig20_burst_loss
world:
  obstacles:
    - {kind: box, center: [2.5, 0.3], size: [0.5, 0.5], height: 0.8}
    - {kind: cylinder, center: [3.8, -1.15], radius: 0.25, height: 0.8}
robot:
  start: {x: 0.0, y: 0.0, theta: 0.0}
graph:
  edges:  # the paper's graph (Fig. 1-2); edges[1] and edges[4] are the wireless links
    - {from: plant.pose, to: sensor.pose}  # physical link on the robot
    - from: sensor.frame
      to: guidance.frame
      channel: {loss: []}
    - {from: guidance.desired, to: controller.desired}
    - {from: plant.odom, to: controller.odom}
    - from: controller.cmd
      to: plant.cmd
      channel:
        loss: [{kind: outages, windows: [[4.0, 6.0], [17.0, 21.0]]}]
    - {from: plant.truth, to: monitor.truth}  # ground truth for the monitor
    - {from: controller.reference, to: monitor.reference}
run:
  duration_s: 30.0
  seed: 1
  mode: lockstep
  transport: zenoh
