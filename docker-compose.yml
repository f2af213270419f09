# docker compose up --build            one replica on http://127.0.0.1:8000
# docker compose up --build --scale upright360=3
#                                      three replicas on host ports 8000-8002
# docker compose --profile proxy up --build --scale upright360=3
#                                      ... and nginx on :8080, least connections over them
# docker compose --profile gpu up --build upright360-gpu
#                                      the GPU variant (onnxruntime-gpu, CUDA) on :8000
# docker compose --profile ray up --build
#                                      a Ray head and a worker from the project's image, and a
#                                      job that levels ./archive/in into ./archive/out on them
x-settings: &settings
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
  UPRIGHT360_JOB_DIR: /jobs  # the video jobs' files: the tmpfs volume below, every replica's
  UPRIGHT360_MAX_VIDEO_BYTES: "500000000"  # 4 jobs x (upload + result) fit in its 4 GB
  UPRIGHT360_MAX_VIDEO_JOBS: "4"

x-ray-image: &ray-image
  build:
    context: .
    args:
      EXTRAS: ray
  image: upright360-ray:0.1.0
  shm_size: 2gb  # Ray's object store
  environment: *settings
  volumes:
    - ./archive:/archive  # the same paths on the driver and on every worker

services:
  upright360:
    build: .
    image: upright360:0.1.0
    ports:
      - "8000-8002:8000"
    environment: *settings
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
          memory: 5g  # 3 GB for the models and requests; the video files its jobs write
    read_only: true  # the image needs no writable root filesystem
    tmpfs:
      - /tmp
    volumes:
      - jobs:/jobs
    restart: unless-stopped

  upright360-gpu:  # untested here (no GPU): docs/deployment.md
    profiles: ["gpu"]
    build:
      context: .
      args:
        ONNXRUNTIME: "onnxruntime-gpu[cuda,cudnn]"
    image: upright360-gpu:0.1.0
    ports:
      - "8000:8000"
    environment:
      <<: *settings
      UPRIGHT360_EXECUTION_PROVIDERS: '["CUDAExecutionProvider", "CPUExecutionProvider"]'
    deploy:
      resources:
        reservations:
          devices:
            - {driver: nvidia, count: 1, capabilities: [gpu]}
    read_only: true
    tmpfs:
      - /tmp
    volumes:
      - jobs:/jobs

  proxy:
    profiles: ["proxy"]
    image: nginx:1.27-alpine
    ports:
      - "8080:8080"
    volumes:
      - ./deploy/nginx.conf:/etc/nginx/nginx.conf:ro
    depends_on:
      upright360:
        condition: service_healthy

  ray-head:
    <<: *ray-image
    profiles: ["ray"]
    command: ["ray", "start", "--head", "--port=6379", "--num-cpus=2", "--block"]

  ray-worker:
    <<: *ray-image
    profiles: ["ray"]
    command: ["ray", "start", "--address=ray-head:6379", "--num-cpus=2", "--block"]
    depends_on: [ray-head]

  archive-job:
    <<: *ray-image
    profiles: ["ray"]
    command: ["upright360", "batch", "/archive/in", "/archive/out", "--engine", "ray", "--address", "ray-head:6379"]
    depends_on: [ray-worker]

volumes:
  jobs:  # video jobs (docs/deployment.md, Video jobs): in memory, shared by the replicas
    driver_opts: {type: tmpfs, device: tmpfs, o: "size=4g,uid=10001,mode=0700"}
