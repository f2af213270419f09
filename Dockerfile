# upright360: the HTTP service with the bundled models (CPU).
FROM python:3.11-slim

RUN useradd --create-home --uid 10001 app
WORKDIR /app
COPY pyproject.toml README.md ./
COPY service ./service
COPY training ./training
COPY models ./models
# the README's first command: install, then serve (here on all interfaces of the container)
RUN python3 -m venv /app/.venv && . /app/.venv/bin/activate && pip install --no-cache-dir -e .
ENV PATH="/app/.venv/bin:$PATH" \
    UPRIGHT360_MODELS_DIR=/app/models
USER app
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=60s --retries=3 \
    CMD python -c "import sys, httpx; sys.exit(httpx.get('http://127.0.0.1:8000/readyz', timeout=4).status_code != 200)"
CMD ["upright360", "serve", "--host", "0.0.0.0", "--port", "8000"]
