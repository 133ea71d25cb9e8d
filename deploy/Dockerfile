# ddm: the server and the client in one image.
#   docker build -f deploy/Dockerfile -t ddm .
# The builder runs the README's own commands (deploy/install-deps.sh, the release preset, the
# tests); the runtime stage has the shared libraries only, a non-root user and /data.

FROM debian:bookworm AS builder
WORKDIR /src
COPY deploy/install-deps.sh deploy/install-deps.sh
RUN ./deploy/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN cmake --preset release && cmake --build --preset release && ctest --preset release \
    && strip build/release/server/ddm-server build/release/client/ddm

FROM debian:bookworm-slim
# Runtime libraries of ddm-server and ddm (ldd → dpkg -S on the builder).
RUN apt-get update -q && apt-get install -y -q --no-install-recommends \
      libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623 libinsighttoolkit5.2 libgdcm3.0 \
      libgmp10 libssl3 libc-ares2 libre2-9 libpng16-16 libopenjp2-7 libcharls2 libjson-c5 \
      libexpat1 libuuid1 zlib1g ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 ddm \
    && useradd --system --uid 10001 --gid ddm --home-dir /data --shell /usr/sbin/nologin ddm \
    && mkdir -p /data && chown ddm:ddm /data
COPY --from=builder /src/build/release/server/ddm-server /src/build/release/client/ddm \
     /usr/local/bin/
USER ddm
VOLUME /data
# 50051: the service (TLS and tokens when configured); 50052: health only, plaintext (probes).
EXPOSE 50051 50052
HEALTHCHECK --interval=15s --timeout=5s --start-period=20s --retries=3 \
  CMD ["ddm", "health", "--server", "127.0.0.1:50052", "--timeout", "4"]
ENTRYPOINT ["ddm-server"]
CMD ["--listen=0.0.0.0:50051", "--health_listen=0.0.0.0:50052", "--data_dir=/data", \
     "--allow_unauthenticated_remote"]
