# Paper Fig. 20 (configs/paper/fig20_burst_loss.yaml, the same scenario) deployed as in the
# paper's set-up (README, "Deploying on several machines"): the sensor, guidance and plant on
# the robot's computer, the controller and the monitor on a base station that also runs the
# launcher and its recorder, all through one Zenoh router, over mutual TLS (`--certs DIR`).
# Replace the router's address, or give every command `--connect tls/HOST:PORT` (or, with
# --insecure on a network you trust, tcp/HOST:PORT). Same content hash as in process.
name: fig20_two_hosts
world:
  obstacles:
    - {kind: box, center: [2.5, 0.3], size: [0.5, 0.5], height: 0.8}
    - {kind: cylinder, center: [3.8, -1.15], radius: 0.25, height: 0.8}
robot:
  start: {x: 0.0, y: 0.0, theta: 0.0}
graph:
  edges:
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
deployment:
  router: tls/10.0.0.1:7447
  hosts:
    robot: [sensor, guidance, plant]
    base: [controller, monitor]
  launcher: base
