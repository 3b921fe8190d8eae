# The lab with a Zenoh router and two emulated rigs, all connecting to the router. `make run` needs none
# of this: the lab then runs its own embedded Zenoh router on loopback. The router image is pinned to the
# version of the eclipse-zenoh wheel in uv.lock (tests/backend/test_rigs.py checks it).
services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    restart: unless-stopped
    command: ["-c", "/etc/zenoh/zenoh-router.json5"]
    volumes:
      - ./deploy/zenoh-router.json5:/etc/zenoh/zenoh-router.json5:ro
    ports:
      - "7447:7447"
  lab:
    build: .
    command: ["erlab", "serve", "--host", "0.0.0.0"]
    environment:
      ERLAB_DATA_DIR: /data
      ERLAB_ZENOH_MODE: peer
      ERLAB_ZENOH_CONNECT: tcp/zenoh:7447
      ERLAB_ZENOH_LISTEN: "[]"
    volumes:
      - lab-data:/data
    ports:
      - "8000:8000"
      - "8081:8081"
    depends_on:
      - zenoh
  rig-pendulum:
    build: .
    command: ["erlab", "rig", "serve", "--plant", "pendulum", "--id", "rig-pendulum", "--friction", "0.0005", "--stiction", "0.0008", "--noise", "0.002", "--connect", "tcp/zenoh:7447"]
    depends_on:
      - zenoh
  rig-goalkeeper:
    build: .
    command: ["erlab", "rig", "serve", "--plant", "goalkeeper", "--id", "rig-goalkeeper", "--connect", "tcp/zenoh:7447"]
    depends_on:
      - zenoh
volumes:
  lab-data: {}
