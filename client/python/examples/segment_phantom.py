#!/usr/bin/python3
"""Segments a synthetic sphere through a running ddm-server with the ddm_client package.

Makes a noisy ball phantom with numpy, uploads it (as RAW float32, content-addressed: a second
run finds it on the server), segments it from one seed with a progress line per snapshot, and
prints the Dice coefficient of the result against the phantom's truth.

    python3 -m venv --system-site-packages venv && venv/bin/pip install ./client/python
    venv/bin/python client/python/examples/segment_phantom.py --server 127.0.0.1:50051

Exit status 0 when the Dice coefficient reaches --min_dice (default 0.95).
"""
import argparse
import sys

import numpy as np

from ddm_client import Client, DdmError, Seed


def phantom(n, noise, seed=1):
    """A ball of radius 0.3 n (intensity 180) in background 40, with Gaussian noise; and its
    truth. Arrays indexed [k, j, i] on a 1 mm grid at the origin."""
    k, j, i = np.indices((n, n, n), dtype=float)
    c = (n - 1) / 2.0
    truth = ((i - c) ** 2 + (j - c) ** 2 + (k - c) ** 2 < (0.3 * n) ** 2).astype(np.int32)
    rng = np.random.default_rng(seed)
    return np.where(truth == 1, 180.0, 40.0) + rng.normal(0, noise, truth.shape), truth


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--server", default="127.0.0.1:50051")
    parser.add_argument("--size", type=int, default=40)
    parser.add_argument("--min_dice", type=float, default=0.95)
    args = parser.parse_args()
    n = args.size
    image, truth = phantom(n, 15.0)
    c = (n - 1) / 2.0

    def progress(s):
        volumes = " ".join("label %d: %.0f mm3" % (l.label, l.volume) for l in s.labels)
        print("iteration %d  %d vertices  %s" % (s.iteration, s.num_vertices, volumes))

    try:
        with Client(args.server) as ddm:
            result = ddm.segment(image, [Seed((c + 1, c - 2, c), n / 10.0, label=1)],
                                 label_names={1: "ball"}, on_snapshot=progress,
                                 name="python example")
    except DdmError as e:
        print("ddm:", e, file=sys.stderr)
        return 1
    both = np.count_nonzero((result.labels == 1) & (truth == 1))
    dice = 2.0 * both / (np.count_nonzero(result.labels == 1) + np.count_nonzero(truth == 1))
    print("final: %s (%s) after %d iterations, %d vertices, Dice %.4f" %
          (result.state, result.stop_reason, result.iterations, len(result.mesh.points), dice))
    return 0 if dice >= args.min_dice and result.state == "finished" else 1


if __name__ == "__main__":
    sys.exit(main())
