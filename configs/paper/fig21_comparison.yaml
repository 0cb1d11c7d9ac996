# Paper Fig. 21 (Section VIII-C): the Fig. 20 course and bursts (fig20_burst_loss.yaml) with a
# baseline controller instead of the switching SMC (35). The paper's "existing SMC [30]" is
# unnamed; this runs Kanayama et al. 1990 (NOTES.md, cpsnav/control/kanayama.py). Its default
# gains (K_x = 10 1/s, K_y = 64 1/m^2) oscillate at the 10 Hz command rate under the P3-DX
# acceleration limits and hit the box at 6.1 s; these gains are ours: K_x = 1 1/s,
# K_y = 9 1/m^2, K_theta = 2 sqrt(K_y) = 6 1/m (critical damping, as the defaults).
# Collision-free with `cpsnav run` (seed 1, clearance 0.186 m).
# For the yang_kim baseline: `--set controller.kind=yang_kim`.
name: fig21_comparison
world:
  obstacles:
    - {kind: box, center: [2.5, 0.3], size: [0.5, 0.5], height: 0.8}
    - {kind: cylinder, center: [3.8, -1.15], radius: 0.25, height: 0.8}
robot:
  start: {x: 0.0, y: 0.0, theta: 0.0}
controller:
  kind: kanayama
  kanayama: {kx: 1.0, ky: 9.0, ktheta: 6.0}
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
