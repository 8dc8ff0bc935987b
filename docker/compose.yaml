# The demo in containers: two SITL vehicles, the companion and the GCS.
#   docker compose -f docker/compose.yaml up --build     then open http://127.0.0.1:8000
name: ecoswarm
services:
  sitl:
    build: {context: .., dockerfile: docker/sitl.Dockerfile}
    command: ["--instances", "2", "--spacing", "5", "--tcp-host", "0.0.0.0",
              "--state-dir", "/data"]
    volumes: ["sitl-state:/data"]
    ports: ["5760:5760", "5770:5770"]
  companion:
    build: {context: .., dockerfile: docker/companion.Dockerfile}
    command: ["--autopilot", "tcp:sitl:5760", "--autopilot", "tcp:sitl:5770",
              "--gcs", "udp:gcs:14550", "--api", "0.0.0.0:8100", "--state-dir", "/data"]
    volumes: ["companion-state:/data"]
    depends_on: [sitl]
    ports: ["8100:8100"]
  gcs:
    build: {context: .., dockerfile: docker/gcs.Dockerfile}
    command: ["--host", "0.0.0.0", "--port", "8000", "--link", "udpin:0.0.0.0:14550",
              "--companion", "http://companion:8100", "--state-dir", "/data"]
    volumes: ["gcs-state:/data"]
    depends_on: [companion]
    ports: ["8000:8000"]
volumes:
  sitl-state: {}
  companion-state: {}
  gcs-state: {}
