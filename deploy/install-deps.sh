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

if [ "${#missing[@]}" -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages already installed"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install-deps: done"
