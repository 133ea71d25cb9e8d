#!/usr/bin/env bash
# Builds the container image with podman and checks it as an operator would: base images made here
# with debootstrap (no image registry needed), the build, a container on a named volume with a
# tokens secret, health inside it, a segmentation from this machine's `ddm` client through the
# published port (Dice), the session list across a SIGKILL and a new container on the same volume,
# uid 10001, no start without tokens, the OCI labels and the image size.
#
#   deploy/test-image.sh [--with-tests] [--rebuild-base] [WORKDIR]
#     --with-tests    run the test suite inside the build (DDM_RUN_TESTS=1; slow: CI runs it)
#     --rebuild-base  make the debootstrapped base images again even if they exist
#     WORKDIR         scratch space (default /var/tmp/ddm-image-test)
# Needs root and a host build of the client (build/release/client/ddm). Exit status 0 = all passed.
set -euo pipefail

with_tests=0 rebuild_base=0 work=/var/tmp/ddm-image-test
for arg in "$@"; do
  case "$arg" in
    --with-tests) with_tests=1 ;;
    --rebuild-base) rebuild_base=1 ;;
    -h | --help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "test-image: unknown option '$arg' (see --help)" >&2; exit 2 ;;
    *) work="$arg" ;;
  esac
done
repo="$(cd "$(dirname "$0")/.." && pwd)"
ddm="$repo/build/release/client/ddm"
image=localhost/ddm:test
container="ddm-image-test"
volume="ddm-image-test-data"
port=50061
say() { echo "test-image: $*"; }
fail() { echo "test-image: FAIL: $*" >&2; exit 1; }
passed=()
ok() { passed+=("$*"); say "ok: $*"; }

if [ "$(id -u)" -ne 0 ]; then fail "must run as root (debootstrap, podman)"; fi
if [ ! -x "$ddm" ]; then
  fail "no host client at $ddm: build first (cmake --preset release && cmake --build --preset release)"
fi
tools=()
command -v podman >/dev/null 2>&1 || tools+=(podman)
command -v runc >/dev/null 2>&1 || tools+=(runc)
command -v debootstrap >/dev/null 2>&1 || tools+=(debootstrap)
if [ "${#tools[@]}" -gt 0 ]; then
  say "installing ${tools[*]} on the host"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${tools[@]}" \
    || fail "apt-get install ${tools[*]}"
fi
mkdir -p "$work"
log="$work/build.log"

# This machine's quirks, handled here (a plain Docker host needs none of them): the build's RUN
# steps use the host's network (a sandbox may have no container bridge), runc (crun may be
# missing or refused), and a file-descriptor limit the sandbox allows.
nofile="$(ulimit -Hn)"
if [ "$nofile" = unlimited ] || [ "$nofile" -gt 65536 ]; then nofile=65536; fi
podman=(podman --runtime "$(command -v runc)")
ulimits=()

# Containers: the same limits; podman's health timers need systemd, which a sandbox may not run,
# so the HEALTHCHECK is run by hand below (podman healthcheck run) instead of on a timer.

# shellcheck disable=SC2317  # Called by the trap.
cleanup() {
  "${podman[@]}" rm -f -t 0 "$container" >/dev/null 2>&1 || true
  "${podman[@]}" rm -f -t 0 "$container-notokens" >/dev/null 2>&1 || true
  "${podman[@]}" volume rm -f "$volume" >/dev/null 2>&1 || true
}
trap cleanup EXIT
cleanup

# 1. Base images from debootstrap: debian:bookworm (minbase, as the official image) and
#    debian:bookworm-slim (the same without documentation, manuals and locales).
if [ "$rebuild_base" -eq 1 ] || ! "${podman[@]}" image exists localhost/debian:bookworm ||
   ! "${podman[@]}" image exists localhost/debian:bookworm-slim; then
  rootfs="$work/rootfs"
  rm -rf "$rootfs"
  say "debootstrap --variant=minbase bookworm (log: $work/debootstrap.log)"
  debootstrap --variant=minbase bookworm "$rootfs" http://deb.debian.org/debian \
    >"$work/debootstrap.log" 2>&1 || { tail -20 "$work/debootstrap.log" >&2; fail "debootstrap"; }
  cat >"$rootfs/etc/apt/sources.list" <<EOF
deb http://deb.debian.org/debian bookworm main
deb http://deb.debian.org/debian bookworm-updates main
deb http://deb.debian.org/debian-security bookworm-security main
EOF
  # Like the official images: no apt lists, no caches.
  rm -rf "$rootfs"/var/lib/apt/lists/* "$rootfs"/var/cache/apt/*.bin
  tar -C "$rootfs" -c . | "${podman[@]}" import -q --change 'CMD ["bash"]' - localhost/debian:bookworm \
    >/dev/null
  cat >"$rootfs/etc/dpkg/dpkg.cfg.d/docker-slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
EOF
  find "$rootfs/usr/share/doc" -mindepth 2 -not -name copyright -not -type d -delete
  rm -rf "$rootfs"/usr/share/man/* "$rootfs"/usr/share/info/* "$rootfs"/usr/share/locale/*
  tar -C "$rootfs" -c . |
    "${podman[@]}" import -q --change 'CMD ["bash"]' - localhost/debian:bookworm-slim >/dev/null
  rm -rf "$rootfs"
  say "base images: localhost/debian:bookworm, localhost/debian:bookworm-slim"
fi

# The highest process limit this machine lets a container set (some sandboxes refuse values far
# below their own hard limit).
nproc=""
for candidate in 65536 32768 16384 4096 1024; do
  if "${podman[@]}" run --rm --ulimit "nofile=${nofile}:${nofile}" \
       --ulimit "nproc=${candidate}:${candidate}" --health-interval disable \
       localhost/debian:bookworm-slim true >/dev/null 2>&1; then
    nproc=$candidate
    break
  fi
done
[ -n "$nproc" ] || fail "no container starts here (podman run of the base image failed)"
ulimits=(--ulimit "nofile=${nofile}:${nofile}" --ulimit "nproc=${nproc}:${nproc}")
build_flags=(--network host "${ulimits[@]}")
run_flags=("${ulimits[@]}" --health-interval disable)
say "container limits: nofile=$nofile nproc=$nproc"

# 2. The image.
revision="$(git -C "$repo" rev-parse HEAD 2>/dev/null || echo unknown)"
if [ -n "$(git -C "$repo" status --porcelain --untracked-files=no 2>/dev/null)" ]; then
  revision="$revision-dirty"
fi
source_url="$(git -C "$repo" config --get remote.origin.url 2>/dev/null || echo "file://$repo")"
# Only where the host has extra CA certificates (a TLS-intercepting proxy): npm in the build
# trusts them through NODE_EXTRA_CA_CERTS, from a read-only mount; the image keeps neither.
shopt -s nullglob
extra_cas=(/usr/local/share/ca-certificates/*.crt)
shopt -u nullglob
if [ "${#extra_cas[@]}" -gt 0 ]; then
  mkdir -p "$work/host-ca"
  cat "${extra_cas[@]}" >"$work/host-ca/extra.pem"
  build_flags+=(-v "$work/host-ca:/run/ddm-host-ca:ro"
                --build-arg NODE_EXTRA_CA_CERTS=/run/ddm-host-ca/extra.pem)
  say "the build trusts the host's extra CA certificates: ${extra_cas[*]}"
fi
say "podman build (DDM_RUN_TESTS=$with_tests; log: $log)"
start=$SECONDS
"${podman[@]}" build --format docker --pull=never "${build_flags[@]}" \
  --build-arg DDM_RUN_TESTS="$with_tests" --build-arg DDM_REVISION="$revision" \
  --build-arg DDM_SOURCE="$source_url" -f "$repo/deploy/Dockerfile" -t "$image" "$repo" \
  >"$log" 2>&1 || { tail -40 "$log" >&2; fail "podman build"; }
ok "image built in $((SECONDS - start)) s"
size_bytes="$("${podman[@]}" image inspect --format '{{.Size}}' "$image")"
labels="$("${podman[@]}" image inspect --format \
  '{{index .Labels "org.opencontainers.image.source"}} {{index .Labels "org.opencontainers.image.revision"}}' "$image")"
[ "$labels" = "$source_url $revision" ] || fail "OCI labels: '$labels'"
ok "OCI labels source=$source_url revision=$revision"
image_env="$("${podman[@]}" image inspect --format '{{.Config.Env}}' "$image")"
case "$image_env" in
  *NODE_EXTRA_CA_CERTS* | *ddm-host-ca*) fail "the build's CA setting leaked into the image" ;;
esac
healthcmd="$("${podman[@]}" image inspect --format '{{.Config.Healthcheck.Test}}' "$image")"
case "$healthcmd" in *health*) ok "HEALTHCHECK kept: $healthcmd" ;; *) fail "no HEALTHCHECK" ;; esac

# 3. Without a tokens file the default command refuses to start.
set +e
out="$("${podman[@]}" run "${run_flags[@]}" --name "$container-notokens" "$image" 2>&1)"
rc=$?
set -e
[ "$rc" -ne 0 ] || fail "the default command started without tokens"
case "$out" in
  *tokens_file*) ok "no tokens: exit $rc, '$(tail -1 <<<"$out")'" ;;
  *) fail "no tokens: exit $rc without naming the tokens file: $out" ;;
esac

# 4. A container on a named volume, tokens as a mounted secret file, the port published.
token="$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')"
printf '%s image-test\n' "$token" >"$work/tokens"
chmod 0644 "$work/tokens"
printf '%s\n' "$token" >"$work/token"
"${podman[@]}" volume create "$volume" >/dev/null
run_container() {
  # (Without systemd, podman logs that it cannot add health timers: expected here, not shown.)
  "${podman[@]}" run -d "${run_flags[@]}" --name "$container" -p "127.0.0.1:$port:50051" \
    -v "$volume:/data" -v "$work/tokens:/run/secrets/ddm_tokens:ro" "$image" >/dev/null \
    2>"$work/run.err" || { cat "$work/run.err" >&2; fail "podman run"; }
  local _
  for _ in $(seq 1 60); do
    if "${podman[@]}" exec "$container" ddm health --server 127.0.0.1:50052 --timeout 2 \
       >/dev/null 2>&1; then return 0; fi
    sleep 1
  done
  "${podman[@]}" logs "$container" >&2 || true
  fail "the container's health never answered SERVING"
}
run_container
ok "ddm health inside the container: $("${podman[@]}" exec "$container" ddm health \
  --server 127.0.0.1:50052 --timeout 4 2>&1 | tail -1)"
"${podman[@]}" healthcheck run "$container" >/dev/null || fail "podman healthcheck run"
ok "the image's HEALTHCHECK passes"
uid="$("${podman[@]}" exec "$container" id -u)"
[ "$uid" = 10001 ] || fail "runs as uid $uid, not 10001"
pid_uid="$("${podman[@]}" top "$container" huser | tail -1 | tr -d ' ')"
ok "runs as uid $uid (server process: $pid_uid)"

# 5. A segmentation from the host's client through the published port.
out_dir="$work/run"
rm -rf "$out_dir" "$work/phantom"*.nii.gz
"$ddm" phantom tori --size 96 --out "$work/phantom.nii.gz" >/dev/null
export DDM_TOKEN="$token"
DDM_TOKEN="wrong-token-0123456789" "$ddm" sessions list --server "127.0.0.1:$port" \
  >/dev/null 2>&1 && fail "a wrong token was accepted"
ok "a wrong token is refused"
"$ddm" segment --server "127.0.0.1:$port" --volume "$work/phantom.nii.gz" \
  --seed 47.5,47.5,47.5,14,1 --edge_length 1.5 --coarse_levels 4.5 --coarse_step 0.8 \
  --truth "$work/phantom_truth.nii.gz" --no_series --quiet \
  --out "$out_dir" || fail "ddm segment through 127.0.0.1:$port"
dice="$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["dice"]["1"])' \
  "$out_dir/summary.json")"
python3 -c 'import sys; sys.exit(0 if float(sys.argv[1]) >= 0.98 else 1)' "$dice" \
  || fail "Dice $dice < 0.98"
ok "segmentation through the published port: Dice $dice"
sid="$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["session_id"])' \
  "$out_dir/summary.json")"
before="$("$ddm" sessions list --server "127.0.0.1:$port" | sort)"
grep -q "$sid" <<<"$before" || fail "session $sid is not listed: $before"

# 6. SIGKILL, then a new container on the same volume: the sessions are still there.
"${podman[@]}" kill -s KILL "$container" >/dev/null
"${podman[@]}" rm -f -t 0 "$container" >/dev/null 2>&1
run_container
after="$("$ddm" sessions list --server "127.0.0.1:$port" | sort)"
[ "$before" = "$after" ] || fail "session list changed across the restart: '$before' vs '$after'"
ok "session list survives SIGKILL + a new container on the volume: $(grep "$sid" <<<"$after")"
"$ddm" result "$sid" --server "127.0.0.1:$port" --truth "$work/phantom_truth.nii.gz" --quiet \
  --out "$work/run2" || fail "ddm result $sid after the restart"
dice2="$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["dice"]["1"])' \
  "$work/run2/summary.json")"
[ "$dice2" = "$dice" ] || fail "the result changed across the restart: Dice $dice2 vs $dice"
ok "the result after the restart is the same (Dice $dice2)"

echo
echo "=== image check ($(date -u +%Y-%m-%dT%H:%MZ)) ==="
printf '  %s\n' "${passed[@]}"
echo "image $image: $((size_bytes / 1000000)) MB"
echo "result: PASS"
