# Paper Fig. 19 (Section VIII-B, case 1): one obstacle, low random losses on both wireless
# links. The paper gives no loss rate ("low values of losses"); ours: independent (Bernoulli)
# losses with p = 0.05 on the depth frames (sensor -> guidance, 30 Hz) and on the velocity
# commands (controller -> plant, 10 Hz). The receivers hold the last value during a loss.
# Course: the first obstacle of configs/two_obstacles.yaml; 25 s. Collision-free with
# `cpsnav run` with these losses, seeds 1-4 (clearance 0.179-0.180 m; 9-16 loss holds, of
# which 4-6 fail the monitor's signed check).
name: fig19_random_loss
world:
  obstacles:
    - {kind: box, center: [2.5, 0.3], size: [0.5, 0.5], height: 0.8}
robot:
  start: {x: 0.0, y: 0.0, theta: 0.0}
graph:
  edges:  # the paper's graph (Fig. 1-2); edges[1] and edges[4] are the wireless links
    - {from: plant.pose, to: sensor.pose}  # physical link on the robot
    - from: sensor.frame
      to: guidance.frame
      channel:
        loss: [{kind: bernoulli, p: 0.05}]
    - {from: guidance.desired, to: controller.desired}
    - {from: plant.odom, to: controller.odom}
    - from: controller.cmd
      to: plant.cmd
      channel:
        loss: [{kind: bernoulli, p: 0.05}]
    - {from: plant.truth, to: monitor.truth}  # ground truth for the monitor
    - {from: controller.reference, to: monitor.reference}
run:
  duration_s: 25.0
  seed: 1
  mode: lockstep
  transport: zenoh
