# One image for the whole backend: the four services (demostore, trainer, predictor, gateway) and
# rtctl, built from Debian 12 packages only. Build from the repository root:
#
#   docker build -f deploy/Dockerfile -t robotteam:latest .
#   docker run --rm robotteam:latest demostore --help
#
# deploy/docker-compose.yml runs the four services from it (docs/deploy.md).

# ---- build: the same Debian packages as a developer's machine (scripts/install-deps.sh is the
# one list), then a Release build of the binaries only (no tests).
FROM debian:bookworm AS build
SHELL ["/bin/bash", "-euo", "pipefail", "-c"]
ARG DEBIAN_FRONTEND=noninteractive
COPY scripts/install-deps.sh /src/scripts/install-deps.sh
RUN /src/scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*

COPY . /src
WORKDIR /src
# x86-64-v3 (AVX2, FMA) is the project's portable default; never ROBOTTEAM_NATIVE for an image.
ARG CMAKE_BUILD_TYPE=Release
ARG BUILD_JOBS=2
RUN cmake -S . -B /build -DCMAKE_BUILD_TYPE=${CMAKE_BUILD_TYPE} -DROBOTTEAM_NATIVE=OFF >/dev/null \
 && cmake --build /build -j${BUILD_JOBS} --target demostore trainer predictor gateway rtctl \
 && mkdir -p /out/bin \
 && cp /build/services/demostore/demostore /build/services/trainer/trainer \
       /build/services/predictor/predictor /build/services/gateway/gateway \
       /build/clients/rtctl/rtctl /out/bin/ \
 && strip --strip-unneeded /out/bin/*
# The runtime stage installs exactly the Debian packages that own the shared libraries the
# binaries load (no -dev packages, no compiler), so the list never drifts from what is linked.
RUN for b in /out/bin/*; do ldd "$b"; done \
      | awk '$2 == "=>" && $3 ~ /^\// {print $3}' | sort -u \
      | while read -r lib; do \
          dpkg -S "$lib" 2>/dev/null || dpkg -S "$(readlink -f "$lib")" 2>/dev/null \
            || dpkg -S "/usr$lib" 2>/dev/null || { echo "no package owns $lib" >&2; exit 1; }; \
        done \
      | sed 's/: .*//; s/, /\n/g' | cut -d: -f1 | sort -u > /out/runtime-packages.txt \
 && echo "runtime packages:" $(cat /out/runtime-packages.txt)

# ---- runtime: slim Debian 12, the runtime libraries, the binaries, a non-root user.
FROM debian:bookworm-slim AS runtime
ARG DEBIAN_FRONTEND=noninteractive
COPY --from=build /out/runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -qq \
 && xargs -a /tmp/runtime-packages.txt apt-get install -y -qq --no-install-recommends \
      ca-certificates \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt
COPY --from=build /out/bin/ /usr/local/bin/
# The protos travel with the image for grpcurl users who prefer files to reflection.
COPY proto/ /usr/local/share/robotteam/proto/

# State lives in volumes mounted at these folders (created here so that a new named volume takes
# the robotteam user's ownership).
RUN useradd --system --uid 10001 --user-group --home-dir /var/lib/robotteam --shell /usr/sbin/nologin robotteam \
 && mkdir -p /var/lib/robotteam/demostore /var/lib/robotteam/trainer /var/lib/robotteam/gateway \
 && chown -R robotteam:robotteam /var/lib/robotteam
USER robotteam:robotteam
WORKDIR /var/lib/robotteam

# Inside a container the services must listen beyond loopback (compose passes --listen
# 0.0.0.0:PORT); outside, loopback stays the default.
EXPOSE 50051 50052 50053 50054
# The services drain in-flight calls on SIGTERM (--shutdown-grace, 10 s by default).
STOPSIGNAL SIGTERM
# No default service: say which one, e.g. `demostore --listen 0.0.0.0:50051 --db ...`.
CMD ["rtctl", "--help"]
