#!/usr/bin/env bash
# Installs every Debian 12 package that ddm's build, tests and benchmarks need.
# Idempotent: safe to run again; used by the README, CI and the container build.
set -euo pipefail

packages=(
  # Toolchain.
  build-essential cmake ninja-build pkg-config git ca-certificates
  # Geometry: CGAL is header-only on top of GMP/MPFR/Boost.
  libcgal-dev libgmp-dev libmpfr-dev libboost-dev
  # Images: ITK (its link needs FFTW named explicitly).
  libinsighttoolkit5-dev libfftw3-dev
  # Wire: gRPC and Protobuf.
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libssl-dev
  # The service tests make a TLS certificate with the openssl command.
  openssl
  # Base library, tests and benchmarks.
  libabsl-dev libgtest-dev libgmock-dev libbenchmark-dev
  # Tests read .vtp files back with a real VTK reader; the Python client runs on Debian's gRPC.
  python3 python3-vtk9 python3-grpcio python3-protobuf
  # Deployment tests: the gateway (nginx), script and manifest checks.
  nginx shellcheck python3-yaml
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
# Node.js runs the Kubernetes schema check; keep a Node.js that is already there.
if ! command -v npm >/dev/null 2>&1; then missing+=(nodejs npm); fi

if [ "${#missing[@]}" -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages already installed"
else
  echo "install-deps: installing ${missing[*]}"
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# The Kubernetes manifests are validated against the API's OpenAPI schemas (tests/deploy), with
# pinned npm packages in a directory of their own.
k8s_tools=/opt/ddm-tools/k8s-schema
if [ ! -f "${k8s_tools}/node_modules/kubernetes-models/package.json" ]; then
  echo "install-deps: installing kubernetes-models into ${k8s_tools}"
  $SUDO mkdir -p "${k8s_tools}"
  $SUDO npm install --prefix "${k8s_tools}" --no-audit --no-fund --silent \
    kubernetes-models@5.1.0 js-yaml@4.1.0
fi
echo "install-deps: done"
