# Paper Fig. 18 (Section VIII-A): the two-obstacle experiment without channel losses.
# Same course as fig20_burst_loss.yaml and fig21_comparison.yaml (configs/two_obstacles.yaml
# with the cylinder moved 0.5 m closer along the robot's path, so that the second avoidance
# ends by 15 s, before Fig. 20's 17-21 s burst). Both wireless links have a channel with an
# empty loss stack: every message arrives, at once. This is the lossless reference of Fig. 20.
# Collision-free: `cpsnav run` (seed 1) min clearance 0.179 m; no loss hold.
name: fig18_no_loss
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
      channel: {loss: []}
    - {from: plant.truth, to: monitor.truth}  # ground truth for the monitor
    - {from: controller.reference, to: monitor.reference}
run:
  duration_s: 30.0
  seed: 1
  mode: lockstep
  transport: zenoh
