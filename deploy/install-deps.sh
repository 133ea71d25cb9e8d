#!/usr/bin/env bash
# Installs the Debian 12 packages that ddm needs, by profile. With no argument: everything the
# README's commands need (build, tests, benchmarks). Idempotent: safe to run again; used by the
# README, CI and the container build.
#
#   deploy/install-deps.sh [--build] [--test] [--runtime]
#     --build    compilers, CMake and the -dev packages (enough to build ddm-server and ddm)
#     --test     what the test suite starts or reads with (Python, VTK, nginx, Node.js, ...)
#     --runtime  the shared libraries that ddm-server and ddm run on, nothing else (the image)
# Every failing step prints its own error and the command that failed; exit status 1.
set -euo pipefail

say() { echo "install-deps: $*"; }
die() { echo "install-deps: $*" >&2; exit 1; }
# Runs a command, printing it; on failure names it (its own error output is not hidden).
run() {
  say "+ $*"
  local rc=0
  "$@" || rc=$?
  if [ "$rc" -ne 0 ]; then die "FAILED (exit $rc): $*"; fi
}

build=0 test=0 runtime=0
if [ "$#" -eq 0 ]; then build=1 test=1; fi
for arg in "$@"; do
  case "$arg" in
    --build) build=1 ;;
    --test) test=1 ;;
    --runtime) runtime=1 ;;
    -h | --help) sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "install-deps: unknown argument '$arg' (see --help)" >&2; exit 2 ;;
  esac
done

packages=()
if [ "$build" -eq 1 ]; then
  packages+=(
    # Toolchain.
    build-essential cmake ninja-build pkg-config git ca-certificates
    # Geometry: CGAL is header-only on top of GMP/MPFR/Boost; TBB for its parallel Delaunay.
    libcgal-dev libgmp-dev libmpfr-dev libboost-dev libtbb-dev
    # Images: ITK (its link needs FFTW named explicitly); DCMTK for DICOM SEG and series
    # written by the client.
    libinsighttoolkit5-dev libfftw3-dev libdcmtk-dev
    # NIfTI voxels inflated in one pass (engine/volume/src/nifti_voxels.cc); VTK files'
    # arrays compressed as VTK reads them (engine/mesh_io: zlib by libdeflate, LZMA by liblzma).
    libdeflate-dev liblzma-dev pkg-config
    # Wire: gRPC and Protobuf.
    libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libssl-dev
    # Base library, tests and benchmarks (built with the rest).
    libabsl-dev libgtest-dev libgmock-dev libbenchmark-dev
    # The live viewer's local web server (ddm view); its page's three.js comes from npm (below).
    libcpp-httplib-dev
  )
fi
if [ "$test" -eq 1 ]; then
  packages+=(
    # The service tests make a TLS certificate with the openssl command.
    openssl
    # Tests read .vtp files back with a real VTK reader; the Python client runs on Debian's gRPC.
    # The Python package is pip-installed into a venv over Debian's grpcio, protobuf and numpy.
    python3 python3-vtk9 python3-grpcio python3-protobuf python3-numpy python3-venv
    # DICOM SEG written by the client is read back by pydicom and checked by dciodvfy.
    python3-pydicom dicom3tools
    # Deployment tests: the gateway (nginx), script and manifest checks.
    nginx shellcheck python3-yaml
    # A real T1 head scan and its BET brain for the real-scan test (Colin27, mricron-data).
    mricron-data
    # CI's fuzz preset: clang with libFuzzer and its sanitizer runtimes (GCC's ASan, UBSan and
    # TSan runtimes come with build-essential).
    clang-14 libclang-rt-14-dev
    # The live viewer's browser test: headless Chromium (WebGL by its SwiftShader), driven by
    # puppeteer-core (npm, below).
    chromium
  )
fi
if [ "$runtime" -eq 1 ]; then
  packages+=(
    # What ddm-server and ddm link (ldd, then dpkg -S, on a build), and the system's CAs.
    libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623 libinsighttoolkit5.2 libgdcm3.0
    libgmp10 libtbb12 libtbbmalloc2 libssl3 libc-ares2 libre2-9 libpng16-16 libopenjp2-7 libcharls2 libjson-c5
    libexpat1 libuuid1 zlib1g libdeflate0 liblzma5 libdcmtk17 libicu72 libxml2 libcpp-httplib0.11 libbrotli1
    ca-certificates
  )
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# Node.js runs the Kubernetes schema check and installs the viewer's three.js; keep a Node.js that
# is already there.
if [ "$((build + test))" -gt 0 ] && ! command -v npm >/dev/null 2>&1; then
  missing+=(nodejs npm)
fi

sudo=()
if [ "$(id -u)" -ne 0 ]; then sudo=(sudo); fi
export DEBIAN_FRONTEND=noninteractive
if [ "${#missing[@]}" -eq 0 ]; then
  say "all ${#packages[@]} packages already installed"
else
  say "installing ${missing[*]}"
  run "${sudo[@]}" apt-get update -q
  run "${sudo[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# Pinned npm packages (package.json and package-lock.json in PINS) installed into DIR when they
# differ from what is there.
npm_pinned() {
  local pins="$1" dir="$2" probe="$3"
  if ! cmp -s "$pins/package-lock.json" "$dir/package-lock.json" ||
     [ ! -f "$dir/node_modules/$probe" ]; then
    say "installing the npm packages pinned by ${pins#"$here/../"} into ${dir} (node $(node --version))"
    run "${sudo[@]}" mkdir -p "$dir"
    run "${sudo[@]}" cp "$pins/package.json" "$pins/package-lock.json" "$dir/"
    run "${sudo[@]}" npm ci --prefix "$dir" --no-audit --no-fund --loglevel=error
  fi
}
here="$(cd "$(dirname "$0")" && pwd)"
# The live viewer's page (three.js; the build copies it beside `ddm`) and its browser test
# (puppeteer-core), pinned by client/view/web/package-lock.json.
if [ "$((build + test))" -gt 0 ]; then
  npm_pinned "$here/../client/view/web" /opt/ddm-tools/viewer three/build/three.module.js
fi

# The Kubernetes manifests are validated against the API's OpenAPI schemas (tests/deploy), with
# the npm packages pinned by tests/deploy/k8s-schema/package-lock.json, in a directory of their own.
if [ "$test" -eq 1 ]; then
  npm_pinned "$here/../tests/deploy/k8s-schema" /opt/ddm-tools/k8s-schema \
    kubernetes-models/package.json
fi
say "done"
