# A user tracking law: the Fig. 20 course (configs/paper/fig20_burst_loss.yaml) with the
# controller's switching SMC (35) replaced by a proportional law (examples/proportional.py),
# built as Proportional(**params). Run it from the project folder (the law is imported from
# the current directory):
#   cpsnav run configs/examples/proportional_law.yaml
# Collision-free over the 30 s (seed 1, in-process; clearance 0.163 m).
name: proportional_law
world:
  obstacles:
    - {kind: box, center: [2.5, 0.3], size: [0.5, 0.5], height: 0.8}
    - {kind: cylinder, center: [3.8, -1.15], radius: 0.25, height: 0.8}
robot:
  start: {x: 0.0, y: 0.0, theta: 0.0}
controller:
  law: "examples.proportional:Proportional"
  params: {kx: 1.0, ky: 4.0, kth: 3.0}
graph:
  edges:  # the paper's graph (Fig. 1-2) with Fig. 20's bursts on the command link
    - {from: plant.pose, to: sensor.pose}
    - from: sensor.frame
      to: guidance.frame
      channel: {loss: []}
    - {from: guidance.desired, to: controller.desired}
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
