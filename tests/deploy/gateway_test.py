"""Three ddm-server replicas on loopback behind a real nginx configured from the same template as
the Kubernetes gateway (deploy/nginx). Through the gateway: uploads spread over the replicas, every
call that names a session lands on the replica that owns it (checked by the replica id in the
responses, by asking each replica directly, and by nginx's access log), snapshot streams work
through the proxy, and a call for a session whose replica is down fails with UNAVAILABLE instead of
being retried elsewhere.

    gateway_test.py DDM_SERVER DDM_CLI RENDER_SCRIPT WORKDIR
"""
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(path):
    for _ in range(400):
        if os.path.exists(path) and os.path.getsize(path) > 0:
            return True
        time.sleep(0.025)
    return False


class Failures:
    def __init__(self):
        self.items = []

    def check(self, ok, what):
        if not ok:
            self.items.append(what)
            print("FAIL:", what, file=sys.stderr)


def main():
    server_bin, cli, render, work = sys.argv[1:5]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    procs = []
    fail = Failures()
    try:
        replicas = []
        for i in range(3):
            rdir = os.path.join(work, "r%d" % i)
            os.makedirs(rdir)
            port_file = os.path.join(rdir, "port")
            procs.append(subprocess.Popen(
                [server_bin, "--listen=127.0.0.1:0", "--replica_id=r%d" % i,
                 "--port_file=" + port_file, "--data_dir=" + os.path.join(rdir, "data")],
                stderr=subprocess.DEVNULL))
            if not wait_for(port_file):
                print("replica r%d did not start" % i, file=sys.stderr)
                return 1
            with open(port_file, encoding="ascii") as f:
                replicas.append(("r%d" % i, "127.0.0.1:" + f.read().strip()))
        gw_dir = os.path.join(work, "gateway")
        os.makedirs(gw_dir)
        os.chmod(gw_dir, 0o777)  # nginx workers (nobody, when run as root) write temp files here.
        gw_port = free_port()
        conf = subprocess.run(
            ["/usr/bin/python3", render, "--listen", "127.0.0.1:%d" % gw_port, "--prefix", gw_dir]
            + ["--replica=%s=%s" % r for r in replicas], capture_output=True, text=True,
            check=True).stdout
        with open(os.path.join(gw_dir, "nginx.conf"), "w", encoding="utf-8") as f:
            f.write(conf)
        nginx = shutil.which("nginx") or "/usr/sbin/nginx"
        procs.append(subprocess.Popen([nginx, "-p", gw_dir, "-c", os.path.join(gw_dir, "nginx.conf")],
                                      stderr=subprocess.DEVNULL))
        gateway = "127.0.0.1:%d" % gw_port

        def ddm(*args, server=gateway, check=True):
            run = subprocess.run([cli] + list(args) + ["--server", server], capture_output=True,
                                 text=True, timeout=300, check=False)
            if check and run.returncode != 0:
                fail.check(False, "ddm %s: %s" % (" ".join(args), run.stderr.strip()))
            return run

        for _ in range(200):
            if ddm("health", check=False).returncode == 0:
                break
            time.sleep(0.05)
        fail.check(ddm("health").returncode == 0, "the gateway answers health checks")
        phantom = os.path.join(work, "sphere.nii.gz")
        subprocess.run([cli, "phantom", "sphere", "--size", "32", "--out", phantom], check=True,
                       capture_output=True)
        # Six segmentations through the gateway, each streamed through nginx.
        sessions = []
        for i in range(6):
            out = os.path.join(work, "run%d" % i)
            ddm("segment", "--quiet", "--volume", phantom, "--seed", "17,14,16,3,1", "--out", out)
            with open(os.path.join(out, "summary.json"), encoding="utf-8") as f:
                summary = json.load(f)
            fail.check(summary["state"] == "finished", "run %d finished through the gateway" % i)
            sessions.append(summary["session_id"])
        owners = {s.split("-s-")[0] for s in sessions}
        fail.check(len(owners) >= 2, "uploads spread over the replicas (owners: %s)" % owners)
        # Each session lives on the replica its id names, and nowhere else.
        for rid, addr in replicas:
            listed = ddm("sessions", "list", server=addr).stdout
            for s in sessions:
                fail.check((s in listed) == s.startswith(rid + "-"),
                           "session %s is on %s only if its id says so" % (s, rid))
        # Calls naming a session reach its owner every time (round robin would miss 2 in 3).
        for s in sessions:
            for _ in range(3):
                fail.check(ddm("sessions", "show", s).returncode == 0, "show %s via gateway" % s)
            out = os.path.join(work, "watch-" + s)
            ddm("watch", s, "--quiet", "--out", out)
            fail.check(os.path.exists(os.path.join(out, "labels.nii.gz")),
                       "watch %s streams through the gateway" % s)
        # Lists say which replica they cover; --replica picks one.
        for rid, _ in replicas:
            listed = ddm("sessions", "list", "--replica", rid).stdout
            mine = [s for s in sessions if s.startswith(rid + "-")]
            fail.check(all(s in listed for s in mine) and
                       not any(s in listed for s in sessions if s not in mine),
                       "sessions list --replica %s lists exactly its sessions" % rid)
        # nginx's log: every routed call went to the upstream of its route.
        addresses = dict(replicas)
        routed = 0
        with open(os.path.join(gw_dir, "access.log"), encoding="utf-8") as f:
            for line in f:
                m = re.search(r'route="([^"]*)" upstream=(\S+)', line)
                if not m or m.group(1) in ("", "-"):  # nginx logs a missing header as "-".
                    continue
                routed += 1
                fail.check(m.group(2) == addresses.get(m.group(1)),
                           "routed call went to its owner: " + line.strip())
        fail.check(routed >= 6 * 5, "the access log shows the routed calls (%d)" % routed)
        # A replica goes down: its sessions are unavailable, not looked up elsewhere.
        down = next(s for s in sessions if s.startswith("r1-")) if any(
            s.startswith("r1-") for s in sessions) else sessions[0]
        victim = int(down.split("-s-")[0][1:])
        procs[victim].terminate()
        procs[victim].wait(timeout=30)
        run = ddm("sessions", "show", down, check=False)
        fail.check(run.returncode != 0 and "NOT_FOUND" not in run.stderr and
                   "not found" not in run.stderr,
                   "a session of a stopped replica fails without a retry elsewhere: %s" %
                   run.stderr.strip())
        print("gateway: %d sessions over replicas %s, %d routed calls checked" %
              (len(sessions), sorted(owners), routed))
        return 1 if fail.items else 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
