# The lab with its Zenoh router and emulated rigs. `make run` needs none of this: it runs an embedded
# Zenoh peer. The rig services arrive with the real-plant work (see docs/rig-protocol.md when present).
services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    restart: unless-stopped
    ports:
      - "7447:7447"
  lab:
    build: .
    command: ["erlab", "serve", "--host", "0.0.0.0"]
    environment:
      ERLAB_DATA_DIR: /data
      ERLAB_ZENOH_CONNECT: tcp/zenoh:7447
    volumes:
      - lab-data:/data
    ports:
      - "8000:8000"
    depends_on:
      - zenoh
volumes:
  lab-data: {}
