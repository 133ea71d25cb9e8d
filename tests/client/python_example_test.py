"""Runs client/python/segment_phantom.py against a real ddm-server process.

    python_example_test.py DDM_SERVER EXAMPLE STUBS WORKDIR
"""
import os
import re
import shutil
import subprocess
import sys
import time


def main():
    server_bin, example, stubs, work = sys.argv[1:5]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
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
        run = subprocess.run(["/usr/bin/python3", example, "--server", "127.0.0.1:" + port,
                              "--stubs", stubs], capture_output=True, text=True, timeout=240,
                             check=False)
        sys.stdout.write(run.stdout)
        sys.stderr.write(run.stderr)
        if run.returncode != 0:
            print("the example failed", file=sys.stderr)
            return 1
        # A busy client may skip early snapshots (it gets the latest one): any evolved iteration.
        streamed = re.search(r"^iteration [1-9][0-9]* ", run.stdout, re.M)
        if "final: SESSION_STATE_FINISHED" not in run.stdout or not streamed:
            print("the example did not stream a finished session", file=sys.stderr)
            return 1
        return 0
    finally:
        server.terminate()
        server.wait(timeout=30)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
