# Random burst losses on the command link (controller -> plant): a Gilbert model given the
# way people talk, loss rate 0-40 % x mean burst 1-20 packets (netem's p and r follow:
# r = 1 / mean_burst, p = r loss_rate / (1 - loss_rate)), on the Fig. 20 course for 20 s,
# the switching SMC. 5 x 5 cells x 10 seeds = 250 runs:
#   cpsnav sweep configs/sweeps/ge_grid.yaml --out out/sweeps/ge_grid
name: ge_grid
scenario: ../paper/fig20_burst_loss.yaml
set:
  - "run.duration_s=20.0"
  - "graph.edges[controller.cmd->plant.cmd].channel.loss=[{kind: gilbert_elliott, loss_rate: 0.0, mean_burst: 1.0}]"
grid:
  graph.edges[controller.cmd->plant.cmd].channel.loss[0].loss_rate: [0.0, 0.1, 0.2, 0.3, 0.4]
  graph.edges[controller.cmd->plant.cmd].channel.loss[0].mean_burst: [1.0, 2.0, 5.0, 10.0, 20.0]
seeds: 10
seed: 1
