# ddm with Docker Compose: the server with a named data volume and a token, and a one-shot client
# that runs the demo (a phantom, segmented through the server) into ./ddm_demo.
#   docker compose -f deploy/compose.yaml up --build
# The token in deploy/tokens.example is an example: replace it (and DDM_TOKEN) before any real use.
name: ddm

services:
  server:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: ddm:latest
    command:
      - --listen=0.0.0.0:50051
      - --health_listen=0.0.0.0:50052
      - --data_dir=/data
      - --tokens_file=/run/secrets/ddm_tokens
      - --workers=2
    secrets:
      - ddm_tokens
    volumes:
      - ddm-data:/data
    ports:
      - "127.0.0.1:50051:50051"
    stop_signal: SIGTERM
    stop_grace_period: 30s
    healthcheck:
      test: ["CMD", "ddm", "health", "--server", "127.0.0.1:50052", "--timeout", "4"]
      interval: 10s
      timeout: 5s
      retries: 5

  demo:
    image: ddm:latest
    depends_on:
      server:
        condition: service_healthy
    entrypoint: ["/bin/sh", "-c"]
    # Root only to write into the bind-mounted ./ddm_demo of the host user.
    user: "0:0"
    environment:
      DDM_TOKEN: ${DDM_TOKEN:-change-me-0123456789abcdef}
    command:
      - >-
        ddm phantom tori --size 96 --out /out/phantom.nii.gz &&
        ddm segment --server server:50051 --volume /out/phantom.nii.gz
        --seed 47.5,47.5,47.5,14,1 --edge_length 1.5 --coarse_levels 4.5 --coarse_step 0.8
        --truth /out/phantom_truth.nii.gz --out /out
    volumes:
      - ./ddm_demo:/out
    restart: "no"

secrets:
  ddm_tokens:
    # "<token> <owner-id> [name]" lines; the demo's DDM_TOKEN must be one of them.
    file: ./tokens.example

volumes:
  ddm-data:
