# The stack as containers: a zenohd router plus every process of configs/stack/<name>.toml
# (simulator, planner, one agent per robot), each a client of the router at tcp/zenoh:7447
# (configs/zenoh/client.json5). One profile per stack:
#
#   docker compose --profile tracks up            # or: --profile aerial-transport, hang-dry
#
# The plain launch without Docker is `pdmp up <name>`; tests/test_stack_compose.py checks that
# this file names exactly the processes, commands and Zenoh configuration of the stack files,
# so the two cannot drift apart. Service names are <stack>-<process id>.

x-stack-process: &stack-process
  image: pdmp-stack:latest
  build:
    context: .
    dockerfile_inline: |
      FROM python:3.11-slim
      WORKDIR /app
      COPY . /app
      RUN pip install --no-cache-dir -e .
  init: true
  working_dir: /app
  environment:
    PDMP_ZENOH_CONFIG: /app/configs/zenoh/client.json5
    PYTHONUNBUFFERED: "1"
    OPENBLAS_NUM_THREADS: "1"
  depends_on:
    - zenoh

services:
  zenoh:
    # Keep the tag equal to the eclipse-zenoh Python package the stack uses.
    image: eclipse/zenoh:1.10.2
    init: true
    command: ["-c", "/cfg/router.json5"]
    volumes:
      - ./configs/zenoh:/cfg:ro
    ports:
      - "7447:7447"
    environment:
      RUST_LOG: info

  # ------------------------------------------------------------------ tracks
  tracks-sim:
    <<: *stack-process
    profiles: ["tracks"]
    command: ["pdmp", "sim-node", "--stack", "configs/stack/tracks.toml", "--speed", "1.0"]

  tracks-planner:
    <<: *stack-process
    profiles: ["tracks"]
    command: ["pdmp", "planner-node", "--stack", "configs/stack/tracks.toml"]

  tracks-agent-pioneer:
    <<: *stack-process
    profiles: ["tracks"]
    command: ["pdmp", "agent", "--robot", "pioneer", "--driver", "sim",
              "--stack", "configs/stack/tracks.toml"]

  # ------------------------------------------------------------------ aerial transport
  aerial-transport-sim:
    <<: *stack-process
    profiles: ["aerial-transport"]
    command: ["pdmp", "sim-node", "--stack", "configs/stack/aerial-transport.toml",
              "--speed", "1.0"]

  aerial-transport-planner:
    <<: *stack-process
    profiles: ["aerial-transport"]
    command: ["pdmp", "planner-node", "--stack", "configs/stack/aerial-transport.toml"]

  aerial-transport-agent-hexacopter_1:
    <<: *stack-process
    profiles: ["aerial-transport"]
    command: ["pdmp", "agent", "--robot", "hexacopter_1", "--driver", "sim",
              "--stack", "configs/stack/aerial-transport.toml"]

  aerial-transport-agent-hexacopter_2:
    <<: *stack-process
    profiles: ["aerial-transport"]
    command: ["pdmp", "agent", "--robot", "hexacopter_2", "--driver", "sim",
              "--stack", "configs/stack/aerial-transport.toml"]

  # ------------------------------------------------------------------ hang-dry
  hang-dry-sim:
    <<: *stack-process
    profiles: ["hang-dry"]
    command: ["pdmp", "sim-node", "--stack", "configs/stack/hang-dry.toml", "--speed", "1.0"]

  hang-dry-planner:
    <<: *stack-process
    profiles: ["hang-dry"]
    command: ["pdmp", "planner-node", "--stack", "configs/stack/hang-dry.toml"]

  hang-dry-agent-pioneer_left:
    <<: *stack-process
    profiles: ["hang-dry"]
    command: ["pdmp", "agent", "--robot", "pioneer_left", "--driver", "sim",
              "--stack", "configs/stack/hang-dry.toml"]

  hang-dry-agent-pioneer_right:
    <<: *stack-process
    profiles: ["hang-dry"]
    command: ["pdmp", "agent", "--robot", "pioneer_right", "--driver", "sim",
              "--stack", "configs/stack/hang-dry.toml"]
