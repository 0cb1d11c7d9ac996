# How long a burst does each controller survive? One outage on the command link
# (controller -> plant) of 0-3 s, starting at a seeded uniform time in [5, 15] s, so that it
# falls on a straight stretch or on an avoidance turn (about 6.4-7.4 s and 13.5-14.3 s) by
# seed. Course and bursts' link as configs/paper/fig20_burst_loss.yaml, 20 s. The three
# controllers with the gains of configs/paper/fig21_comparison.yaml for Kanayama (the
# monitor judges every controller against the switching SMC's reaching law, k1 = 5, k2 = 2).
# 7 x 3 cells x 20 seeds = 420 runs:
#   cpsnav sweep configs/sweeps/burst_length.yaml --out out/sweeps/burst_length
name: burst_length
scenario: ../paper/fig20_burst_loss.yaml
set:
  - "run.duration_s=20.0"
  - "graph.edges[controller.cmd->plant.cmd].channel.loss=[{kind: burst, length_s: 0.0, window: [5.0, 15.0]}]"
  - "controller.kanayama={kx: 1.0, ky: 9.0, ktheta: 6.0}"
grid:
  graph.edges[controller.cmd->plant.cmd].channel.loss[0].length_s: {start: 0.0, stop: 3.0, num: 7}
  controller.kind: [switching_smc, kanayama, yang_kim]
seeds: 20
seed: 1
