"""Default flags, as a user runs them, against a real ddm-server: `ddm phantom`, then `ddm
segment` with the seeds and nothing else; the run must end CONVERGED.

  head:    the head phantom, one seed (radius 15 mm) at the brain's centre: the brain (inside
           its outer surface, ventricles included), Dice >= 0.93 against its mask, one piece.
  head3:   the head phantom, three materials from one seed each at the points `ddm phantom`
           prints: CSF (radius 1.2 mm, in the 3 mm layer over the vertex), grey matter (1.2 mm,
           in the 2.5 mm cortex), white matter (10 mm): each Dice >= 0.85 against the tissues.
  head_bg: the head phantom, the brain seed and six background seeds (label 0, radius 2 mm) at
           the skull points `ddm phantom head` prints (as a Slicer user clicks the background):
           the seeds compete on the voxels first; brain Dice >= 0.95, one piece.
  ch2_bg:  a real T1 scan we did not make: Colin27 (ch2.nii.gz of Debian's mricron-data, 1 mm,
           181x217x181), one brain seed (radius 15 voxels) and eight background clicks (label 0,
           radius 3 voxels) on the scalp, skull and neck around it, in voxel units; brain Dice
           >= 0.94 against the package's BET brain (ch2bet.nii.gz > 0), one piece.
  tori128: the noisy linked tori at 128³, one seed (radius 19 mm) at the centre, overlapping
           both: Dice >= 0.99, two components of genus 1 (χ 0).

    default_flags_test.py CASE DDM_SERVER DDM_CLI WORKDIR
"""
import gzip
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import time


def phantom_seed(stdout, what):
    """The point `ddm phantom head` printed for `what`, as "x,y,z", or None."""
    found = re.search(re.escape(what) + r"\s+--seed ([-0-9.]+),([-0-9.]+),([-0-9.]+),R,LABEL",
                      stdout)
    return ",".join(found.groups()) if found else None


MRICRON_TEMPLATES = "/usr/share/mricron/templates"

# ch2_bg's seeds, voxel indices and radii in voxels: the brain's centre, then background clicks
# above the vertex, left, right, behind, in front, and three in the neck below.
CH2_SEEDS = ["90.6,103.6,80.8,15,1", "110,103,161,3,0", "14,103,80,3,0", "168,103,80,3,0",
             "110,200,80,3,0", "110,15,80,3,0", "55,95,12,3,0", "125,95,12,3,0", "90,150,12,3,0"]


def brain_mask(bet, out):
    """Writes the label image bet > 0 (1 = brain) from a uint8 NIfTI; False if it is not one."""
    with gzip.open(bet, "rb") as f:
        data = f.read()
    if len(data) < 352 or struct.unpack("<i", data[:4])[0] != 348:
        return False
    datatype, = struct.unpack("<h", data[70:72])
    offset = int(struct.unpack("<f", data[108:112])[0])
    if datatype != 2:  # DT_UNSIGNED_CHAR: one byte a voxel, so bytes map to labels directly.
        return False
    with gzip.open(out, "wb") as f:
        f.write(data[:offset] + data[offset:].translate(bytes([0] + [1] * 255)))
    return True


def make_phantom(case, cli, work):
    """Writes the case's volume; returns (volume, truth, seeds) or None."""
    if case == "ch2_bg":
        scan = os.path.join(MRICRON_TEMPLATES, "ch2.nii.gz")
        truth = os.path.join(work, "ch2_brain.nii.gz")
        if not os.path.exists(scan) or not brain_mask(os.path.join(MRICRON_TEMPLATES,
                                                                   "ch2bet.nii.gz"), truth):
            print("no Colin27 T1 in", MRICRON_TEMPLATES, "(deploy/install-deps.sh installs "
                  "mricron-data)", file=sys.stderr)
            return None
        return scan, truth, CH2_SEEDS
    if case in ("head", "head3", "head_bg"):
        head = os.path.join(work, "head.nii.gz")
        phantom = subprocess.run([cli, "phantom", "head", "--out", head], capture_output=True,
                                 text=True, timeout=300, check=False)
        if phantom.returncode != 0:
            print("ddm phantom head failed:", phantom.stderr, file=sys.stderr)
            return None
    if case == "head3":
        points = [phantom_seed(phantom.stdout, w) for w in ("CSF", "grey matter", "white matter")]
        if None in points:
            print("missing seed points in:", phantom.stdout, file=sys.stderr)
            return None
        seeds = [points[0] + ",1.2,1", points[1] + ",1.2,2", points[2] + ",10,3"]
        return head, os.path.join(work, "head_truth.nii.gz"), seeds
    if case in ("head", "head_bg"):
        centre = re.search(r"brain centre\s+--seed ([-0-9.]+),([-0-9.]+),([-0-9.]+),R,LABEL",
                           phantom.stdout)
        if not centre:
            print("no brain centre in:", phantom.stdout, file=sys.stderr)
            return None
        seeds = [",".join(centre.groups()) + ",15,1"]
        if case == "head_bg":
            skull = re.findall(r"skull\s+--seed ([-0-9.]+,[-0-9.]+,[-0-9.]+),R,LABEL",
                               phantom.stdout)
            if len(skull) != 6:
                print("not six skull points in:", phantom.stdout, file=sys.stderr)
                return None
            seeds += [point + ",2,0" for point in skull]
        return head, os.path.join(work, "head_brain.nii.gz"), seeds
    tori = os.path.join(work, "tori.nii.gz")
    phantom = subprocess.run([cli, "phantom", "tori", "--size", "128", "--out", tori],
                             capture_output=True, text=True, timeout=300, check=False)
    if phantom.returncode != 0:
        print("ddm phantom tori failed:", phantom.stderr, file=sys.stderr)
        return None
    return tori, os.path.join(work, "tori_truth.nii.gz"), ["63.5,63.5,63.5,19,1"]


def check(case, summary):
    """The case's problems (empty: passed)."""
    problems = []
    if summary["state"] != "finished" or summary["stop_reason"] != "converged":
        problems.append("not converged: %s/%s" % (summary["state"], summary["stop_reason"]))
    if case == "head3":
        for label, name in (("1", "CSF"), ("2", "grey matter"), ("3", "white matter")):
            if summary["dice"][label] < 0.85:
                problems.append("%s Dice %.4f < 0.85" % (name, summary["dice"][label]))
        return problems
    dice = summary["dice"]["1"]
    label = summary["labels"][0]
    if case in ("head", "head_bg", "ch2_bg"):
        least = {"head": 0.93, "head_bg": 0.95, "ch2_bg": 0.94}[case]
        if dice < least:
            problems.append("brain Dice %.4f < %.2f" % (dice, least))
        if label["components"] != 1:
            problems.append("%d components" % label["components"])
    else:
        if dice < 0.99:
            problems.append("tori Dice %.4f < 0.99" % dice)
        if label["components"] != 2 or label["euler_characteristic"] != 0:
            problems.append("%d components, χ %d (two tori: 2, 0)" %
                            (label["components"], label["euler_characteristic"]))
    return problems


def main():
    case, server_bin, cli, work = sys.argv[1:5]
    if case not in ("head", "head3", "head_bg", "ch2_bg", "tori128"):
        print("unknown case", case, file=sys.stderr)
        return 2
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    made = make_phantom(case, cli, work)
    if made is None:
        return 1
    volume, truth, seeds = made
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
        out = os.path.join(work, "out")
        seed_flags = [flag for seed in seeds for flag in ("--seed", seed)]
        units = ["--seed_space", "voxel"] if case == "ch2_bg" else []
        run = subprocess.run([cli, "segment", "--server", "127.0.0.1:" + port, "--volume", volume]
                             + units + seed_flags + ["--truth", truth, "--out", out, "--quiet"],
                             capture_output=True, text=True, timeout=900, check=False)
        sys.stderr.write(run.stderr[-3000:])
        if run.returncode != 0:
            print("ddm segment failed with status", run.returncode, file=sys.stderr)
            return 1
        with open(os.path.join(out, "summary.json"), encoding="utf-8") as f:
            summary = json.load(f)
        print("%s: Dice %s, %s after %d iterations, %.1f s" %
              (case, " ".join("%s: %.4f" % (l, summary["dice"][l])
                              for l in sorted(summary["dice"]) if l in ("1", "2", "3")),
               summary["stop_reason"], summary["iterations"], summary["wall_seconds"]))
        problems = check(case, summary)
        for p in problems:
            print(p, file=sys.stderr)
        return 1 if problems else 0
    finally:
        server.terminate()
        server.wait(timeout=30)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
