# Faults as data (cpsnav.faults; README, "Faults in simulated time"): the Fig. 18 course
# (configs/paper/fig18_no_loss.yaml) with the controller's process crashing at 6.0 s, during
# the first avoidance manoeuvre, and restarting at 7.0 s with its state lost. Meanwhile the
# plant holds the last command it got (receiver hold) and the monitor judges the 1 s without
# commands as a loss hold. The command link also loses its connection for 0.5 s at 12 s (a
# partition) and corrupts every depth frame sent during 20-20.5 s, which the guidance's
# CRC-32 check rejects and counts. Same hash every time, on both buses.
name: controller_restart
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
faults:
  - {kind: crash, node: controller, at_s: 6.0, restart_s: 7.0}
  - {kind: partition, edge: controller.cmd->plant.cmd, at_s: 12.0, for_s: 0.5}
  - {kind: corrupt, edge: sensor.frame->guidance.frame, at_s: 20.0, for_s: 0.5, bits: 3}
run:
  duration_s: 30.0
  seed: 1
  mode: lockstep
  transport: zenoh
