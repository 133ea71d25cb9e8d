"""Static checks of deploy/: the Kubernetes manifests parse and name what the deployment needs,
the gateway ConfigMap embeds exactly what the template renders, compose.yaml parses, and the
Dockerfile follows the README (install-deps.sh, the release preset, the tests) with a runtime
stage whose packages cover every shared library the binaries load (ldd, here, on the same
Debian). No container engine or cluster runs here: this is what can be verified without one.

    manifests_test.py REPO_ROOT DDM_SERVER DDM_CLI
"""
import glob
import os
import re
import shlex
import subprocess
import sys

import yaml

FAILURES = []


def check(ok, what):
    if not ok:
        FAILURES.append(what)
        print("FAIL:", what, file=sys.stderr)


def main():
    root, server_bin, cli_bin = sys.argv[1:4]
    docs = []
    for path in sorted(glob.glob(os.path.join(root, "deploy/k8s/*.yaml"))):
        with open(path, encoding="utf-8") as f:
            docs += [(path, d) for d in yaml.safe_load_all(f) if d]
    by_kind = {}
    for path, d in docs:
        check(d.get("apiVersion") and d.get("kind") and d.get("metadata", {}).get("name"),
              "%s: apiVersion, kind and metadata.name" % path)
        by_kind.setdefault(d["kind"], []).append(d)
    sts = by_kind["StatefulSet"][0]
    spec = sts["spec"]
    pod = spec["template"]["spec"]
    container = pod["containers"][0]
    check(spec["volumeClaimTemplates"][0]["metadata"]["name"] == "data", "one data PVC per replica")
    check(any(m["mountPath"] == "/data" and m["name"] == "data" for m in container["volumeMounts"]),
          "the PVC is mounted at /data")
    check(pod["securityContext"].get("fsGroup") == 10001 and pod["securityContext"].get("runAsNonRoot"),
          "non-root pod with fsGroup for the data volume")
    ports = {p["name"]: p["containerPort"] for p in container["ports"]}
    for probe in ["readinessProbe", "livenessProbe", "startupProbe"]:
        check(container[probe].get("grpc", {}).get("port") == ports["health"],
              "%s is a native gRPC probe on the plaintext health port" % probe)
    args = " ".join(container["args"])
    check("--health_listen=0.0.0.0:%d" % ports["health"] in args, "the health port is served")
    check('--replica_id="r${HOSTNAME##*-}"' in args, "the replica id comes from the pod ordinal")
    check("--tokens_file=" in args, "replicas require tokens")
    res = container["resources"]
    check(res["requests"].get("cpu") and res["requests"].get("memory") and
          res["limits"].get("memory"), "resource requests and limits")
    configmaps = {d["metadata"]["name"]: d for d in by_kind["ConfigMap"]}
    check(container["envFrom"][0]["configMapRef"]["name"] in configmaps, "flags from a ConfigMap")
    for var in re.findall(r"\$\{([A-Z_]+)\}", args):
        check(var in configmaps["ddm-config"]["data"], "flag variable %s is in ddm-config" % var)
    secrets = {d["metadata"]["name"] for d in by_kind["Secret"]}
    for v in pod["volumes"]:
        if "secret" in v:
            check(v["secret"]["secretName"] in secrets, "secret %s exists" % v["secret"]["secretName"])
    services = {d["metadata"]["name"]: d for d in by_kind["Service"]}
    check(services[spec["serviceName"]]["spec"].get("clusterIP") == "None",
          "the StatefulSet's service is headless")
    # The gateway: the embedded nginx.conf is what the template renders, with one route per replica.
    with open(os.path.join(root, "deploy/k8s/gateway.yaml"), encoding="utf-8") as f:
        command = re.search(r"^# render-command: (.*)$", f.read(), re.M).group(1)
    argv = shlex.split(command)
    rendered = subprocess.run(["/usr/bin/python3", os.path.join(root, argv[0])] + argv[1:],
                              capture_output=True, text=True, check=True).stdout
    conf = configmaps["ddm-gateway"]["data"]["nginx.conf"]
    check(conf.strip() == rendered.strip(), "gateway ConfigMap == rendered template")
    routes = re.findall(r"^\s+(r\d+) ddm-(\d+)\.ddm\.ddm\.svc\.cluster\.local:50051;", conf, re.M)
    check(len(routes) == spec["replicas"] and all(r[0] == "r" + r[1] for r in routes),
          "one route r<n> → ddm-<n> per StatefulSet replica")
    for directive in ["grpc_next_upstream off", "client_max_body_size 0", "grpc_read_timeout",
                      "grpc_send_timeout", "resolver ", "ssl_certificate ",
                      "map $http_x_ddm_route"]:
        check(directive in conf, "gateway configuration has %s" % directive)
    gw = next(d for d in by_kind["Deployment"] if d["metadata"]["name"] == "ddm-gateway")
    check(any(v.get("configMap", {}).get("name") == "ddm-gateway"
              for v in gw["spec"]["template"]["spec"]["volumes"]), "the gateway mounts its conf")
    # compose.yaml.
    with open(os.path.join(root, "deploy/compose.yaml"), encoding="utf-8") as f:
        compose = yaml.safe_load(f)
    check({"server", "demo"} <= set(compose["services"]), "compose has the server and the demo")
    check(any("ddm-data" in v for v in compose["services"]["server"]["volumes"]),
          "compose: a named data volume")
    check(any("--tokens_file" in a for a in compose["services"]["server"]["command"]),
          "compose: the server has a token")
    # The Dockerfile.
    with open(os.path.join(root, "deploy/Dockerfile"), encoding="utf-8") as f:
        docker = f.read()
    for needle in ["FROM debian:bookworm AS builder", "./deploy/install-deps.sh --build",
                   "cmake --preset release", "cmake --build --preset release",
                   "ctest --preset release", "ARG DDM_RUN_TESTS=1", "FROM debian:bookworm-slim",
                   "install-deps.sh --runtime", "USER 10001:10001", "VOLUME /data",
                   "EXPOSE 50051", "HEALTHCHECK", '"ddm", "health"',
                   '"--tokens_file=/run/secrets/ddm_tokens"', "org.opencontainers.image.revision",
                   "org.opencontainers.image.source"]:
        check(needle in docker, "Dockerfile has %s" % needle)
    check("--allow_unauthenticated_remote" not in docker,
          "the image's default command does not serve without tokens")
    # Sources are copied after the dependency layer, deploy/ after the build.
    order = [docker.find(s) for s in ["RUN if [ \"$DDM_RUN_TESTS\" = 1 ]; then ./deploy/install-deps.sh",
                                       "COPY engine engine", "RUN cmake --preset release",
                                       "COPY deploy deploy", "then ctest --preset release"]]
    check(-1 not in order and order == sorted(order),
          "Dockerfile layers: dependencies, sources, build, deploy/, tests")
    with open(os.path.join(root, ".dockerignore"), encoding="utf-8") as f:
        ignored = f.read().split()
    for pattern in ["build/", ".git/", "**/*.md"]:
        check(pattern in ignored, ".dockerignore leaves out %s" % pattern)
    # The runtime packages are install-deps.sh's --runtime profile.
    with open(os.path.join(root, "deploy/install-deps.sh"), encoding="utf-8") as f:
        script = f.read()
    block = re.search(r'if \[ "\$runtime" -eq 1 \]; then\n\s*packages\+=\((.*?)\n\s*\)', script,
                      re.S).group(1)
    packages = set(re.sub(r"#.*", "", block).split())
    libraries = set()
    decoder_bin = os.path.join(os.path.dirname(server_bin), "ddm-decode")
    check("/src/build/release/server/ddm-decode" in docker, "the image has ddm-decode")
    for binary in [server_bin, decoder_bin, cli_bin]:
        for line in subprocess.run(["ldd", binary], capture_output=True, text=True,
                                   check=True).stdout.splitlines():
            m = re.search(r"=> (/\S+)", line)
            if m:
                libraries.add(m.group(1))
                libraries.add(os.path.realpath(m.group(1)))
    # One dpkg query for all (paths dpkg does not know, e.g. symlinks, are skipped).
    owners = subprocess.run(["dpkg", "-S"] + sorted(libraries), capture_output=True, text=True,
                            check=False).stdout
    needed = {line.split(":")[0] for line in owners.splitlines() if ": /" in line}
    base = {"libc6", "libgcc-s1", "libstdc++6"}  # In bookworm-slim already.
    missing = sorted(needed - packages - base)
    check(not missing, "the runtime stage installs the binaries' libraries (missing: %s)" % missing)
    print("deploy: %d manifests, %d runtime packages checked against ldd" % (len(docs), len(needed)))
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
