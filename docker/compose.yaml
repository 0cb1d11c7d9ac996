# Fig. 20 over containers: a Zenoh router, one container per node of the graph, and the
# launcher (`cpsnav run`, with the recorder) writing run.mcap to a host folder.
# The router and agent commands: README, "Deploying on several machines".
#
#   python docker/build.py                       # the image `cpsnav` (CPSNAV_IMAGE to change)
#   docker-compose -f docker/compose.yaml run --rm launcher   # starts the others first
#   docker-compose -f docker/compose.yaml down
# (`run launcher` exits with the launcher's status; `up --abort-on-container-exit` would stop
# the launcher as soon as the first agent leaves, perhaps before it has written its files.)
#
# Every container gets the same scenario, the same --set and the same run id (an agent with
# another scenario is refused). The deployment puts each node in a host group of its own and
# nothing but the recorder on the launcher's. The containers share one internal network
# (nothing leaves the machine), so plain TCP to the router is allowed with --insecure; with
# certificates, give the router and every session its TLS settings instead.

x-scenario: &scenario configs/paper/fig20_burst_loss.yaml
x-router: &router tcp/router:7447
x-run: &run ${RUN_ID:-fig20-compose}
x-deployment: &deployment >-
  deployment={hosts: {sensor: [sensor], guidance: [guidance], controller: [controller],
  plant: [plant], monitor: [monitor], launcher: []}, launcher: launcher}

x-cpsnav: &cpsnav
  image: ${CPSNAV_IMAGE:-cpsnav}
  networks: [run]
  depends_on:
    router: {condition: service_healthy}

services:
  router:
    image: ${CPSNAV_IMAGE:-cpsnav}
    networks: [run]
    command: [router, --listen, "tcp/0.0.0.0:7447", --insecure]
    healthcheck:  # the router accepts connections
      test: [CMD, python, -c, "import socket; socket.create_connection(('127.0.0.1', 7447), 1)"]
      interval: 1s
      timeout: 2s
      retries: 30

  sensor:
    <<: *cpsnav
    command: [agent, sensor, --config, *scenario, --set, *deployment,
              --connect, *router, --run, *run, --insecure]
  guidance:
    <<: *cpsnav
    command: [agent, guidance, --config, *scenario, --set, *deployment,
              --connect, *router, --run, *run, --insecure]
  controller:
    <<: *cpsnav
    command: [agent, controller, --config, *scenario, --set, *deployment,
              --connect, *router, --run, *run, --insecure]
  plant:
    <<: *cpsnav
    command: [agent, plant, --config, *scenario, --set, *deployment,
              --connect, *router, --run, *run, --insecure]
  monitor:
    <<: *cpsnav
    command: [agent, monitor, --config, *scenario, --set, *deployment,
              --connect, *router, --run, *run, --insecure]

  launcher:  # starts the recorder, waits for the five agents, runs the lockstep
    <<: *cpsnav
    depends_on:
      router: {condition: service_healthy}
      sensor: {condition: service_started}
      guidance: {condition: service_started}
      controller: {condition: service_started}
      plant: {condition: service_started}
      monitor: {condition: service_started}
    command: [run, *scenario, --set, *deployment, --connect, *router, --run, *run,
              --insecure, --out, /out/fig20, --overwrite]
    volumes:
      - ${CPSNAV_OUT:-../out/compose}:/out  # run.mcap, summary.json, logs/ (relative: docker/)

networks:
  run:
    internal: true  # no route off the machine
