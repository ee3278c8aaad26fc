# chronos-py server image: coordinator + embedded Zenoh router + synthetic humans (one image for both).
#
#   docker compose up                       # the demo session of docker-compose.yml
#   docker build -t chronos-py .            # just the image
#
# torch is pinned (2.13.0, as in pyproject.toml) and installed FIRST from PyTorch's CPU-only wheel
# index, so the image carries the ~200 MB CPU build instead of a multi-GB CUDA one; the later
# `pip install .[server]` then finds the pin already satisfied and keeps it.
# Override the index with --build-arg TORCH_INDEX_URL=... (e.g. a lab mirror).

ARG PYTHON_VERSION=3.11

# ---------------------------------------------------------------- build stage: a venv with everything
FROM python:${PYTHON_VERSION}-slim AS build
ARG TORCH_VERSION=2.13.0
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/chronos
ENV PATH=/opt/chronos/bin:$PATH
RUN pip install --upgrade pip \
 && pip install "torch==${TORCH_VERSION}" --index-url "${TORCH_INDEX_URL}"
WORKDIR /src
# Dependencies first (cached while only the code changes), then the package itself.
COPY pyproject.toml setup.py README.md ./
COPY chronos_py ./chronos_py
COPY participants ./participants
COPY policies ./policies
COPY protocols ./protocols
RUN pip install ".[server]" \
 && python -c "import torch, zenoh, mcap; assert torch.__version__.startswith('${TORCH_VERSION}'), torch.__version__; assert not torch.cuda.is_available()" \
 && chronos-server --help >/dev/null && chronos-synth --help >/dev/null

# ---------------------------------------------------------------- runtime stage
FROM python:${PYTHON_VERSION}-slim
LABEL org.opencontainers.image.title="chronos-py" \
      org.opencontainers.image.description="Chronos coordinator (40 Hz, embedded Zenoh router, MCAP recording) and synthetic humans"
COPY --from=build /opt/chronos /opt/chronos
ENV PATH=/opt/chronos/bin:$PATH PYTHONUNBUFFERED=1 OMP_NUM_THREADS=1
RUN useradd --create-home --uid 10001 chronos \
 && mkdir -p /recordings && chown chronos:chronos /recordings
USER chronos
WORKDIR /home/chronos
VOLUME ["/recordings"]
# Zenoh (TCP) - the one port participants' computers connect to.
EXPOSE 7447/tcp
CMD ["chronos-server", "--protocol", "demo.yaml", "--record", "/recordings", "--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
