# ddm: the server and the client in one image.
#   docker build -f deploy/Dockerfile -t ddm .                            (builds, runs the tests)
#   docker build -f deploy/Dockerfile --build-arg DDM_RUN_TESTS=0 -t ddm .  (skips the tests)
# The builder runs the README's own commands (deploy/install-deps.sh, the release preset and, by
# default, the tests); the runtime stage has the shared libraries only (install-deps.sh --runtime),
# a non-root user (uid 10001) and /data. Layers: dependencies, then sources, then deploy/ (tests
# read it), so an edit to a script or a manifest does not rebuild the code. deploy/test-image.sh
# builds and checks this image with podman.

FROM debian:bookworm AS builder
# 1 runs ctest --preset release in the build (≈ the README's test command); 0 skips it (CI runs it).
ARG DDM_RUN_TESTS=1
# Behind a TLS-intercepting proxy, npm (the test tools) needs the proxy's CA: pass a PEM file
# mounted into the build (deploy/test-image.sh does so where the host has extra CAs). A build
# argument: it is not kept in the image.
ARG NODE_EXTRA_CA_CERTS
WORKDIR /src
COPY deploy/install-deps.sh deploy/install-deps.sh
COPY tests/deploy/k8s-schema tests/deploy/k8s-schema
COPY client/view/web/package.json client/view/web/package-lock.json client/view/web/
RUN if [ "$DDM_RUN_TESTS" = 1 ]; then ./deploy/install-deps.sh --build --test; \
    else ./deploy/install-deps.sh --build; fi \
    && rm -rf /var/lib/apt/lists/*
COPY CMakeLists.txt CMakePresets.json ./
COPY proto proto
COPY engine engine
COPY server server
COPY client client
COPY tests tests
RUN cmake --preset release \
    && if [ "$DDM_RUN_TESTS" = 1 ]; then cmake --build --preset release; \
       else cmake --build --preset release --target ddm-server ddm-decode ddm; fi
COPY deploy deploy
COPY .ci .ci
COPY .dockerignore .dockerignore
RUN if [ "$DDM_RUN_TESTS" = 1 ]; then ctest --preset release; fi \
    && strip build/release/server/ddm-server build/release/server/ddm-decode \
             build/release/client/ddm

FROM debian:bookworm-slim
# Where the image was built from (deploy/test-image.sh passes them).
ARG DDM_SOURCE=unknown
ARG DDM_REVISION=unknown
LABEL org.opencontainers.image.title="ddm" \
      org.opencontainers.image.description="Segmentation service: Delaunay deformable models over gRPC" \
      org.opencontainers.image.source="${DDM_SOURCE}" \
      org.opencontainers.image.revision="${DDM_REVISION}"
COPY deploy/install-deps.sh /tmp/install-deps.sh
RUN /tmp/install-deps.sh --runtime \
    && rm -rf /var/lib/apt/lists/* /tmp/install-deps.sh \
    && groupadd --system --gid 10001 ddm \
    && useradd --system --uid 10001 --gid ddm --home-dir /data --shell /usr/sbin/nologin ddm \
    && mkdir -p /data && chown ddm:ddm /data
COPY --from=builder /src/build/release/server/ddm-server /src/build/release/server/ddm-decode \
     /src/build/release/client/ddm /usr/local/bin/
# The live viewer's page (`ddm view` finds it in ../share/ddm/viewer beside its binary).
COPY --from=builder /src/build/release/client/viewer /usr/local/share/ddm/viewer
USER 10001:10001
VOLUME /data
# 50051: the service (bearer tokens; TLS when configured); 50052: health only, plaintext (probes).
EXPOSE 50051 50052
HEALTHCHECK --interval=15s --timeout=5s --start-period=20s --retries=3 \
  CMD ["ddm", "health", "--server", "127.0.0.1:50052", "--timeout", "4"]
ENTRYPOINT ["ddm-server"]
# Tokens are required: mount a "<token> <name>" file at /run/secrets/ddm_tokens (a secret). Without
# one the server refuses to start; a local-only run must say so (deploy/README.md).
CMD ["--listen=0.0.0.0:50051", "--health_listen=0.0.0.0:50052", "--data_dir=/data", \
     "--tokens_file=/run/secrets/ddm_tokens"]
