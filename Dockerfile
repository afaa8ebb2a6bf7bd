# The ISM GI demo server. CPU hosts render with Mesa's llvmpipe through EGL; on an NVIDIA host the same
# image renders on the GPU through glvnd's EGL when run with the NVIDIA container toolkit, e.g.
#   docker run --gpus all -e NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility -p 8000:8000 ism-gi
# (the toolkit mounts the driver's EGL vendor library and its glvnd JSON when "graphics" is asked for).
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}

# Runtime only: Python, glvnd's libEGL with Mesa's EGL + llvmpipe, libatomic for Mitsuba's drjit, nothing to
# compile with (moderngl, glcontext, numpy, Pillow and Mitsuba come as manylinux wheels).
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      python3 python3-venv libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libgles2 libglvnd0 libatomic1 \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*

WORKDIR /app
COPY pyproject.toml README.md ./
# Dependencies from pyproject.toml, less matplotlib (only the benchmark's plot needs it), with the
# reference extra (Mitsuba 3: the path-traced ground truth the page measures against and compares
# with); the project itself runs from /app (its shaders/ and web/ live beside the packages). Test
# suites of the dependencies and pip's caches are dropped to keep the image small.
RUN python3 -m venv /opt/venv \
 && python3 -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; deps = p['dependencies'] + p['optional-dependencies']['reference']; print('\n'.join(d for d in deps if not d.startswith('matplotlib')))" \
      > /tmp/requirements.txt \
 && /opt/venv/bin/pip install --no-cache-dir --disable-pip-version-check -r /tmp/requirements.txt \
 && rm /tmp/requirements.txt \
 && find /opt/venv \( -name __pycache__ -o -name tests -path '*/numpy/*' \) -prune -exec rm -rf {} +
COPY renderer ./renderer
COPY server ./server
COPY shaders ./shaders
COPY web ./web
# The project's scenes (Cornell box OBJs, Sibenik, Sponza; credits in scenes/README.md).
COPY scenes ./scenes

# A home of its own that it can write (Mesa's shader cache, the reference cache: ~/.cache); a
# read-only deployment mounts a volume there or sets HOME (deploy/k8s: HOME=/cache).
RUN useradd --system --uid 10001 --create-home --home-dir /home/ism --shell /usr/sbin/nologin ism
USER ism

ENV ISM_HOST=0.0.0.0 \
    ISM_PORT=8000 \
    ISM_SCENE_DIRS='["/app/scenes"]' \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
  CMD ["/opt/venv/bin/python", "-c", "import urllib.request, sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4).status != 200)"]
CMD ["/opt/venv/bin/python", "-m", "server"]
