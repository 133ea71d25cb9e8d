"""The real-scan path on the head phantom, as a user runs it: `ddm phantom head`, then `ddm
segment` with default flags and one seed (radius 15 mm) at the brain's centre, against a real
ddm-server. The brain (inside its outer surface, ventricles included) must come out with Dice
>= 0.93 against the phantom's brain mask, and the run must end CONVERGED.

    head_phantom_test.py DDM_SERVER DDM_CLI WORKDIR
"""
import json
import os
import re
import shutil
import subprocess
import sys
import time


def main():
    server_bin, cli, work = sys.argv[1:4]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    head = os.path.join(work, "head.nii.gz")
    phantom = subprocess.run([cli, "phantom", "head", "--out", head], capture_output=True,
                             text=True, timeout=300, check=False)
    if phantom.returncode != 0:
        print("ddm phantom head failed:", phantom.stderr, file=sys.stderr)
        return 1
    centre = re.search(r"brain centre\s+--seed ([-0-9.]+),([-0-9.]+),([-0-9.]+),R,LABEL",
                       phantom.stdout)
    if not centre:
        print("no brain centre in:", phantom.stdout, file=sys.stderr)
        return 1
    port_file = os.path.join(work, "port")
    server = subprocess.Popen([server_bin, "--listen=127.0.0.1:0", "--port_file=" + port_file,
                               "--data_dir=" + os.path.join(work, "data")],
                              stderr=subprocess.DEVNULL)
    try:
        for _ in range(400):
            if os.path.exists(port_file):
                break
            time.sleep(0.025)
        with open(port_file, encoding="ascii") as f:
            port = f.read().strip()
        out = os.path.join(work, "brain")
        seed = ",".join(centre.groups()) + ",15,1"
        run = subprocess.run([cli, "segment", "--server", "127.0.0.1:" + port, "--volume", head,
                              "--seed", seed, "--label", "brain:1",
                              "--truth", os.path.join(work, "head_brain.nii.gz"),
                              "--out", out, "--quiet"],
                             capture_output=True, text=True, timeout=900, check=False)
        sys.stderr.write(run.stderr[-3000:])
        if run.returncode != 0:
            print("ddm segment failed with status", run.returncode, file=sys.stderr)
            return 1
        with open(os.path.join(out, "summary.json"), encoding="utf-8") as f:
            summary = json.load(f)
        print("brain: Dice %.4f, %s after %d iterations, %.1f s" %
              (summary["dice"]["1"], summary["stop_reason"], summary["iterations"],
               summary["wall_seconds"]))
        problems = []
        if summary["state"] != "finished" or summary["stop_reason"] != "converged":
            problems.append("not converged: %s/%s" % (summary["state"], summary["stop_reason"]))
        if summary["dice"]["1"] < 0.93:
            problems.append("brain Dice %.4f < 0.93" % summary["dice"]["1"])
        if summary["labels"][0]["components"] != 1:
            problems.append("%d components" % summary["labels"][0]["components"])
        for p in problems:
            print(p, file=sys.stderr)
        return 1 if problems else 0
    finally:
        server.terminate()
        server.wait(timeout=30)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
