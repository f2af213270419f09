# docker compose up --build            one replica on http://127.0.0.1:8000
# docker compose up --build --scale upright360=3
#                                      three replicas on host ports 8000-8002 (put a load
#                                      balancer in front, or let clients pick a port)
services:
  upright360:
    build: .
    image: upright360:0.1.0
    ports:
      - "8000-8002:8000"
    environment:
      UPRIGHT360_MODELS_DIR: /app/models
      UPRIGHT360_MAX_UPLOAD_BYTES: "50000000"
      UPRIGHT360_MAX_WIDTH: "12000"
      UPRIGHT360_MAX_HEIGHT: "6000"
      UPRIGHT360_UPRIGHT_THREADS: "1"
      UPRIGHT360_DEPTH_THREADS: "1"
      UPRIGHT360_IMAGE_THREADS: "1"
      UPRIGHT360_UPRIGHT_MODEL: upright-int8
      UPRIGHT360_INFERENCE_WORKERS: "3"
      UPRIGHT360_MAX_QUEUE: "16"
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, httpx; sys.exit(httpx.get('http://127.0.0.1:8000/readyz', timeout=4).status_code != 200)"]
      interval: 15s
      timeout: 5s
      start_period: 60s
      retries: 3
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 3g
    read_only: true  # the image needs no writable root filesystem
    tmpfs:
      - /tmp
    restart: unless-stopped
