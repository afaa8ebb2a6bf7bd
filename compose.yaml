# docker compose up              -> the CPU demo (Mesa llvmpipe) on http://localhost:8000
# docker compose --profile gpu up ism-gpu  -> the same image on an NVIDIA GPU (NVIDIA container toolkit)
services:
  ism:
    build: .
    image: ism-gi:latest
    ports:
      - "8000:8000"
    environment:
      ISM_MAX_CLIENTS: "16"
    restart: unless-stopped

  ism-gpu:
    profiles: ["gpu"]
    image: ism-gi:latest
    build: .
    ports:
      - "8001:8000"
    environment:
      NVIDIA_DRIVER_CAPABILITIES: graphics,compute,utility
      ISM_STREAM_VPL_COUNT: "1024"
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu, graphics]
    restart: unless-stopped
