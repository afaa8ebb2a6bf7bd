# Several replicas of the demo behind HAProxy with sticky streams (docs/deploy.md):
#   docker compose -f deploy/compose.yaml up --build --scale ism=3          -> http://localhost:8080
#   docker compose -f deploy/compose.yaml --profile gpu up --build --scale ism=0 --scale ism-gpu=1
#                                   (NVIDIA container toolkit; every ism-gpu replica gets the first GPU:
#                                   docs/deploy.md says how to give several GPUs one replica each)
# HAProxy finds the replicas through Docker's DNS (the name "ism": one A record per container) and
# checks each one's /api/ready; a page and its stream stay on one replica through a cookie.
x-replica: &replica
  image: ism-gi:latest
  build:
    context: ..
    dockerfile: Dockerfile
  expose:
    - "8000"
  environment: &replica-env
    ISM_HOST: 0.0.0.0
    ISM_PORT: "8000"
    # Users reach the replicas through HAProxy under any name: the stream still checks the page's
    # Origin against the Host it was served at. ISM_REPLICA_NAME is left unset: hostname:port, the
    # container's id, is unique per replica.
    ISM_ALLOWED_HOSTS: '["*"]'
    ISM_MAX_CLIENTS: "16"
    # Behind HAProxy every client comes from its address (unless uvicorn trusts X-Forwarded-For, set
    # by HAProxy: FORWARDED_ALLOW_IPS): the per-address cap would cap the whole replica.
    ISM_MAX_CLIENTS_PER_ADDRESS: "16"
    FORWARDED_ALLOW_IPS: "*"   # only HAProxy reaches the replicas (no published port)
    ISM_DRAIN_S: "10"
  # docker compose stop / scale down sends SIGTERM: the replica drains (no new streams, running ones
  # closed with 1012 after their frame, the pages reconnect elsewhere) and exits within ISM_DRAIN_S.
  stop_grace_period: 20s
  restart: unless-stopped

services:
  ism:
    <<: *replica

  ism-gpu:
    <<: *replica
    profiles: ["gpu"]
    environment:
      <<: *replica-env
      NVIDIA_DRIVER_CAPABILITIES: graphics,compute,utility
      ISM_REQUIRE_GPU: "1"
      ISM_STREAM_VPL_COUNT: "1024"
      ISM_FIT_MAX_SIDE: "1024"
    networks:
      default:
        aliases: [ism]   # HAProxy resolves "ism": these replicas too
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu, graphics, compute, utility]

  haproxy:
    image: haproxy:2.6   # starts before any replica is up: its DNS slots fill as they come
    ports:
      - "8080:8080"
      - "127.0.0.1:8404:8404"   # the stats page, on this host only
    environment:
      ISM_FRONT: ":8080"
      ISM_STATS: ":8404"
      ISM_REPLICAS_DNS: "ism:8000"
    volumes:
      - ./haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    restart: unless-stopped
