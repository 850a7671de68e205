# The flycore server: REST API, front page and the 3-D viewer (relayed at /viewer/) on 8000.
#   docker build -t flycore .
#   docker run --rm -p 8000:8000 -v flycore-data:/data flycore
# (viser itself listens on the container's loopback only: the image always has a token.)
# Listening on 0.0.0.0 inside the container exposes the API to whoever can reach the
# published ports: use it on a trusted network only (see docs/api.md).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache
# dartpy's wheel links libGL (and through it X11) even headless; the slim image has
# neither (found by `make docker-check`: "libGL.so.1: cannot open shared object file").
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY pyproject.toml README.md ./
COPY flycore flycore
COPY presets presets
COPY benchmarks benchmarks
COPY server server
COPY web web
RUN pip install . && rm -rf /src

RUN useradd --create-home --uid 1000 flycore && mkdir /data && chown flycore /data
USER flycore
WORKDIR /home/flycore
EXPOSE 8000
VOLUME /data
CMD ["flycore", "serve", "hover", "--host", "0.0.0.0", "--data-dir", "/data"]
