#!/usr/bin/python3
"""Renders deploy/nginx/ddm-gateway.conf.template into an nginx.conf.

  render_gateway.py --listen 8080 --replica r0=ddm-0.ddm:50051 --replica r1=... \\
                    --any ddm:50051 --resolver kube-dns.kube-system.svc.cluster.local
  render_gateway.py --listen 127.0.0.1:9000 --replica r0=127.0.0.1:5001 ... --prefix /tmp/gw

--any HOST:PORT names the address used for calls without a route (Kubernetes: the headless
service, resolved at request time); without it, an upstream group of all replicas is used.
--resolver is needed when addresses are DNS names (nginx resolves variable targets at run time).
--tls_cert/--tls_key terminate TLS at the gateway (PEM paths as nginx sees them).
--prefix writes a self-contained configuration for a foreground nginx in that directory (pid,
logs and temp files there), as the tests run it.
"""
import argparse
import os
import sys

TEMPLATE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "ddm-gateway.conf.template")


def render(listen, replicas, any_target=None, resolver=None, prefix=None, tls=None):
    """replicas: list of (replica id, host:port)."""
    with open(TEMPLATE, encoding="utf-8") as f:
        text = f.read()
    main = ""
    access_log = "/dev/stdout"
    if prefix:
        main = "\n".join([
            "daemon off;",
            "worker_processes 1;",
            "pid %s/nginx.pid;" % prefix,
            "error_log %s/error.log notice;" % prefix,
        ])
        access_log = "%s/access.log" % prefix
        temps = "\n".join("  %s_temp_path %s/%s;" % (t, prefix, t)
                          for t in ["client_body", "proxy", "fastcgi", "uwsgi", "scgi"])
        text = text.replace("http {\n", "http {\n" + temps + "\n", 1)
    pool = ""
    if any_target is None:
        pool = "  upstream ddm_any {\n%s\n  }" % "\n".join(
            "    server %s;" % addr for _, addr in replicas)
        any_target = "ddm_any"
    routes = "\n".join("    %s %s;" % (rid, addr) for rid, addr in replicas)
    for key, value in [("@@MAIN@@", main), ("@@ACCESS_LOG@@", access_log),
                       ("@@RESOLVER@@", "  resolver %s valid=10s;" % resolver if resolver else ""),
                       ("@@POOL@@", pool), ("@@ANY@@", any_target), ("@@ROUTES@@", routes),
                       ("@@LISTEN@@", listen), ("@@SSL@@", "ssl " if tls else ""),
                       ("@@TLS@@", "    ssl_certificate %s;\n    ssl_certificate_key %s;\n" % tls
                        if tls else "")]:
        text = text.replace(key, value)
    return text


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--listen", required=True)
    parser.add_argument("--replica", action="append", default=[], help="ID=HOST:PORT")
    parser.add_argument("--any")
    parser.add_argument("--resolver")
    parser.add_argument("--prefix")
    parser.add_argument("--tls_cert")
    parser.add_argument("--tls_key")
    args = parser.parse_args()
    replicas = []
    for r in args.replica:
        rid, sep, addr = r.partition("=")
        if not sep or not rid or not addr:
            parser.error("--replica %s: expected ID=HOST:PORT" % r)
        replicas.append((rid, addr))
    if not replicas:
        parser.error("give at least one --replica")
    if bool(args.tls_cert) != bool(args.tls_key):
        parser.error("--tls_cert and --tls_key go together")
    tls = (args.tls_cert, args.tls_key) if args.tls_cert else None
    sys.stdout.write(render(args.listen, replicas, args.any, args.resolver, args.prefix, tls))


if __name__ == "__main__":
    main()
