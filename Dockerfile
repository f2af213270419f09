# upright360: the HTTP service with the bundled models (CPU), in two stages.
# Stage 1 builds a wheel of the runtime package (service/ only: no training code, no tests).
FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml README.md ./
COPY service ./service
RUN pip wheel --no-cache-dir --no-deps --wheel-dir /wheels .

# Stage 2: the runtime and models/, run as a non-root user; works with a read-only root
# filesystem (compose mounts a tmpfs on /tmp, where several workers keep their metrics).
FROM python:3.11-slim
# EXTRAS=ray adds Ray for archive jobs (docker compose --profile ray)
ARG EXTRAS=""
RUN useradd --create-home --uid 10001 app
COPY --from=build /wheels /wheels
# the README's first command, from a wheel instead of an editable checkout
RUN wheel=$(ls /wheels/*.whl) && pip install --no-cache-dir "$wheel${EXTRAS:+[$EXTRAS]}" \
    && rm -rf /wheels
WORKDIR /app
COPY models ./models
ENV UPRIGHT360_MODELS_DIR=/app/models \
    PYTHONDONTWRITEBYTECODE=1
USER app
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=60s --retries=3 \
    CMD python -c "import sys, httpx; sys.exit(httpx.get('http://127.0.0.1:8000/readyz', timeout=4).status_code != 200)"
CMD ["upright360", "serve", "--host", "0.0.0.0", "--port", "8000"]
