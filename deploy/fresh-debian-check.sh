#!/usr/bin/env bash
# Runs the README's two commands, exactly as written, as root in a bare Debian 12 made with
# debootstrap: what a newcomer on a fresh machine gets. Prints each command's time and exit status,
# the chroot's `node --version`, and the test summary.
#
#   deploy/fresh-debian-check.sh DIR      (DIR: a new or empty directory; needs root)
#
# Only where the host has them, the host's extra CA certificates (/usr/local/share/ca-certificates)
# and proxy settings (*_proxy variables, apt's Acquire::*::Proxy) are copied in, so that the check
# also works behind a TLS-intercepting proxy; the output says what was copied. Set
# DDM_DEBOOTSTRAP_CACHE=FILE.tgz to keep the downloaded base packages between runs (the base is
# still unpacked anew). Exit status: 0 when both commands exit 0.
set -euo pipefail

if [ "$#" -ne 1 ]; then
  echo "usage: $0 DIR" >&2
  exit 2
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "fresh-debian-check: must run as root (debootstrap, chroot, mount)" >&2
  exit 2
fi
repo="$(cd "$(dirname "$0")/.." && pwd)"
root="$(mkdir -p "$1" && cd "$1" && pwd)"
if [ -n "$(ls -A "$root")" ]; then
  echo "fresh-debian-check: $root is not empty; give a new or empty directory" >&2
  exit 2
fi
mirror="http://deb.debian.org/debian"
log="$root.log"
say() { echo "fresh-debian-check: $*"; }

# The README's first code block: its non-comment lines are the two commands.
mapfile -t commands < <(awk '/^```sh/ {inblock = 1; next} inblock && /^```/ {exit}
                             inblock && !/^#/ && NF {print}' "$repo/README.md")
if [ "${#commands[@]}" -ne 2 ]; then
  echo "fresh-debian-check: expected 2 commands in README.md's first sh block, found ${#commands[@]}" >&2
  exit 1
fi

if ! command -v debootstrap >/dev/null 2>&1; then
  say "installing debootstrap on the host"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q debootstrap >"$log" 2>&1 || {
    cat "$log" >&2
    exit 1
  }
fi

# Undo every mount on exit, whatever happens.
mounts=()
# shellcheck disable=SC2317  # Called by the trap.
cleanup() {
  local i
  for ((i = ${#mounts[@]} - 1; i >= 0; i--)); do umount -l "${mounts[$i]}" 2>/dev/null || true; done
}
trap cleanup EXIT
bind() {  # bind SOURCE TARGET-INSIDE-ROOT
  mkdir -p "$root$2"
  mount --bind "$1" "$root$2"
  mounts+=("$root$2")
}

# 1. A bare bookworm (the default variant: what a minimal server install has).
say "debootstrap bookworm into $root (log: $log)"
start=$SECONDS
dbs_args=(--include=ca-certificates)
cache="${DDM_DEBOOTSTRAP_CACHE:-}"
if [ -n "$cache" ] && [ ! -f "$cache" ]; then
  debootstrap "${dbs_args[@]}" --make-tarball="$cache" bookworm "$root.tarball-work" "$mirror" \
    >>"$log" 2>&1 || { tail -20 "$log" >&2; exit 1; }
  rm -rf "$root.tarball-work"
fi
if [ -n "$cache" ]; then dbs_args+=(--unpack-tarball="$cache"); fi
debootstrap "${dbs_args[@]}" bookworm "$root" "$mirror" >>"$log" 2>&1 || {
  tail -20 "$log" >&2
  exit 1
}
cat >"$root/etc/apt/sources.list" <<EOF
deb $mirror bookworm main
deb $mirror bookworm-updates main
deb http://deb.debian.org/debian-security bookworm-security main
EOF
say "base system in $((SECONDS - start)) s"

# 2. The host's network setup, only what it has.
env_vars=(HOME=/root TERM=dumb LANG=C.UTF-8
          PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin)
shopt -s nullglob
extra_cas=(/usr/local/share/ca-certificates/*.crt)
shopt -u nullglob
if [ "${#extra_cas[@]}" -gt 0 ]; then
  cp "${extra_cas[@]}" "$root/usr/local/share/ca-certificates/"
  chroot "$root" update-ca-certificates >>"$log" 2>&1
  say "copied the host's extra CA certificates: ${extra_cas[*]}"
else
  say "the host has no extra CA certificates; none copied"
fi
proxies=()
for var in http_proxy https_proxy no_proxy HTTP_PROXY HTTPS_PROXY NO_PROXY; do
  if [ -n "${!var:-}" ]; then proxies+=("$var"); env_vars+=("$var=${!var}"); fi
done
apt_proxy="$(apt-config dump 2>/dev/null | grep -i '^Acquire::[a-z]*::Proxy ' || true)"
if [ -n "$apt_proxy" ]; then
  printf '%s\n' "$apt_proxy" >"$root/etc/apt/apt.conf.d/90host-proxy"
  proxies+=("apt Acquire::*::Proxy")
fi
if [ "${#proxies[@]}" -gt 0 ]; then
  say "copied the host's proxy settings: ${proxies[*]}"
else
  say "the host has no proxy settings; none copied"
fi
cp /etc/resolv.conf "$root/etc/resolv.conf"

# 3. The working tree (tracked and untracked files, not ignored ones such as build/).
mkdir -p "$root/root/ddm"
(cd "$repo" && git ls-files -z --cached --others --exclude-standard |
  tar --null -T - --ignore-failed-read -cf - 2>/dev/null) | tar -xf - -C "$root/root/ddm"
say "copied the working tree ($(find "$root/root/ddm" -type f | wc -l) files)"

mkdir -p "$root/proc" "$root/sys"
mount -t proc proc "$root/proc" && mounts+=("$root/proc")
mount -t sysfs sys "$root/sys" && mounts+=("$root/sys")
bind /dev /dev
bind /dev/pts /dev/pts

# 4. The README's commands, as written, each in a fresh login-like environment.
status=0
times=()
for i in "${!commands[@]}"; do
  cmd="${commands[$i]}"
  say "command $((i + 1)): $cmd"
  start=$SECONDS
  set +e
  chroot "$root" /usr/bin/env -i "${env_vars[@]}" /bin/bash -c "cd /root/ddm && $cmd" \
    </dev/null 2>&1 | tee "$root.command$((i + 1)).log"
  rc=${PIPESTATUS[0]}
  set -e
  times+=("command $((i + 1)): exit $rc in $((SECONDS - start)) s")
  if [ "$rc" -ne 0 ]; then status=1; fi
done

echo
echo "=== fresh Debian 12 check ($(date -u +%Y-%m-%dT%H:%MZ)) ==="
printf '%s\n' "${times[@]}"
echo "node --version in the chroot: $(chroot "$root" /bin/sh -c 'node --version' 2>&1 || true)"
echo "test summary: $(grep -E 'tests passed|tests failed' "$root.command2.log" | tail -1 || true)"
grep -E '^\s+[0-9]+ - .*\((Failed|Timeout|Not Run|Subprocess)' "$root.command2.log" || true
echo "result: $([ "$status" -eq 0 ] && echo PASS || echo FAIL)"
exit "$status"
