# upright360: the HTTP service with the bundled models, in two stages, on Debian's Python 3.11.
# BASE: a Debian bookworm image (tests/test_container.py builds this one from Debian's packages
# where no registry is reachable). ONNXRUNTIME: the ONNX Runtime package, onnxruntime-gpu for the
# GPU variant (docs/deployment.md). EXTRAS=ray adds Ray for archive jobs (compose --profile ray).
ARG BASE=debian:bookworm-slim

# Stage 1 builds a wheel of the runtime package (service/ only: no training code, no tests).
FROM ${BASE} AS build
RUN apt-get update && apt-get install -y --no-install-recommends python3 python3-venv \
    && rm -rf /var/lib/apt/lists/* && python3 -m venv /opt/build
WORKDIR /src
COPY pyproject.toml README.md ./
COPY service ./service
RUN /opt/build/bin/pip wheel --no-cache-dir --no-deps --wheel-dir /wheels .

# Stage 2: the runtime and models/, run as a non-root user; works with a read-only root
# filesystem (compose mounts a tmpfs on /tmp, where several workers keep their metrics).
FROM ${BASE}
ARG EXTRAS=""
ARG ONNXRUNTIME=onnxruntime
RUN apt-get update && apt-get install -y --no-install-recommends python3 python3-venv \
    && rm -rf /var/lib/apt/lists/* && useradd --create-home --uid 10001 app
COPY --from=build /wheels /wheels
# the README's first command, from a wheel instead of an editable checkout, in a virtual
# environment (Debian's Python is externally managed); another ONNX Runtime replaces the CPU one
RUN python3 -m venv /opt/upright360 && wheel=$(ls /wheels/*.whl) \
    && /opt/upright360/bin/pip install --no-cache-dir "$wheel${EXTRAS:+[$EXTRAS]}" \
    && if [ "$ONNXRUNTIME" != onnxruntime ]; then \
         /opt/upright360/bin/pip uninstall -y onnxruntime \
         && /opt/upright360/bin/pip install --no-cache-dir "$ONNXRUNTIME"; fi \
    && rm -rf /wheels
WORKDIR /app
COPY models ./models
ENV PATH=/opt/upright360/bin:$PATH \
    UPRIGHT360_MODELS_DIR=/app/models \
    PYTHONDONTWRITEBYTECODE=1
USER app
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=60s --retries=3 \
    CMD python -c "import sys, httpx; sys.exit(httpx.get('http://127.0.0.1:8000/readyz', timeout=4).status_code != 200)"
CMD ["upright360", "serve", "--host", "0.0.0.0", "--port", "8000"]
