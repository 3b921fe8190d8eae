# The lab with a Zenoh router and two emulated rigs, all connecting to the router. `make run` needs none
# of this: the lab then runs its own embedded Zenoh router on loopback. The router image is pinned to the
# version of the eclipse-zenoh wheel in uv.lock. The router authenticates every connection by user name
# and password (deploy/zenoh-credentials.txt: change them) and applies deploy/zenoh-router.json5's access
# control; tests/backend/test_deploy.py runs this same arrangement as processes on loopback.
services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    restart: unless-stopped
    command: ["-c", "/etc/zenoh/zenoh-router.json5"]
    volumes:
      - ./deploy/zenoh-router.json5:/etc/zenoh/zenoh-router.json5:ro
      - ./deploy/zenoh-credentials.txt:/etc/zenoh/credentials.txt:ro
    ports:
      - "7447:7447"
  lab:
    build: .
    command: ["erlab", "serve", "--host", "0.0.0.0"]
    environment:
      ERLAB_DATA_DIR: /data
      ERLAB_ZENOH_MODE: client
      ERLAB_ZENOH_CONNECT: tcp/zenoh:7447
      ERLAB_ZENOH_LISTEN: "[]"
      ERLAB_ZENOH_USER: lab
      ERLAB_ZENOH_PASSWORD: change-me-lab
    volumes:
      - lab-data:/data
    ports:
      - "8000:8000"
      - "8081:8081"
    depends_on:
      - zenoh
  rig-pendulum:
    build: .
    command: ["erlab", "rig", "serve", "--plant", "pendulum", "--id", "rig-pendulum", "--friction", "0.0005", "--stiction", "0.0008", "--noise", "0.002", "--connect", "tcp/zenoh:7447", "--mode", "client", "--user", "rig-pendulum"]
    environment:
      ERLAB_ZENOH_PASSWORD: change-me-pendulum
    depends_on:
      - zenoh
  rig-goalkeeper:
    build: .
    command: ["erlab", "rig", "serve", "--plant", "goalkeeper", "--id", "rig-goalkeeper", "--connect", "tcp/zenoh:7447", "--mode", "client", "--user", "rig-goalkeeper"]
    environment:
      ERLAB_ZENOH_PASSWORD: change-me-goalkeeper
    depends_on:
      - zenoh
volumes:
  lab-data: {}
