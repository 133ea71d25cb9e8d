#!/usr/bin/python3
"""The live viewer end to end, as a user runs it: ddm-server, a session on the two-balls phantom
seeded in one ball, `ddm view SESSION --volume FILE`, then Debian's chromium (headless,
SwiftShader WebGL) driven by puppeteer-core through viewer_page_test.mjs: the page receives
snapshots, draws the mesh, and a click on the axial slice at the other ball adds a seed (one more
component, on the page and on the server). The screenshot is kept as SCREENSHOT. Then `ddm
segment --view` serves the page of its own session (keyed, and it stays up after the run).

  viewer_test.py DDM DDM_SERVER SCREENSHOT NODE_MODULES
"""
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))


def wait_for(predicate, seconds, what):
    end = time.time() + seconds
    while time.time() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    sys.exit(f"viewer_test: timed out waiting for {what}")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    ddm, server_bin, screenshot, node_modules = sys.argv[1:5]
    work = tempfile.mkdtemp(prefix="ddm_viewer_")
    env = dict(os.environ, DDM_CACHE_DIR=os.path.join(work, "cache"),
               DDM_VIEWER_NODE_MODULES=node_modules)
    procs = []
    try:
        out = subprocess.run([ddm, "phantom", "balls", "--size", "48", "--out",
                              os.path.join(work, "balls.nii.gz")], check=True,
                             capture_output=True, text=True, env=env).stdout
        balls = re.findall(r"--seed ([-\d.]+),([-\d.]+),([-\d.]+),([-\d.]+)", out)
        assert len(balls) == 2, out
        port_file = os.path.join(work, "port")
        server = subprocess.Popen([server_bin, "--listen=127.0.0.1:0", "--data_dir=" +
                                   os.path.join(work, "data"), "--port_file=" + port_file,
                                   "--workers=2"], stderr=open(os.path.join(work, "server.log"), "w"))
        procs.append(server)
        port = wait_for(lambda: os.path.exists(port_file) and open(port_file).read().strip(), 30,
                        "ddm-server")
        address = f"127.0.0.1:{port}"
        # A session that runs until it is cancelled, seeded in the first ball.
        seed = ",".join(balls[0])
        segment = subprocess.Popen(
            [ddm, "segment", "--server", address, "--volume", os.path.join(work, "balls.nii.gz"),
             "--seed", seed, "--max_iterations", "20000", "--displacement_tolerance", "0",
             "--volume_tolerance", "0", "--out", os.path.join(work, "out"), "--quiet"],
            stderr=subprocess.DEVNULL, env=env)
        procs.append(segment)

        def session_id():
            listing = subprocess.run([ddm, "sessions", "list", "--server", address],
                                     capture_output=True, text=True).stdout
            m = re.search(r"(r0-s-[0-9a-f]+)", listing)
            return m and m.group(1)

        session = wait_for(session_id, 120, "the session")
        # `ddm view` on it, with its volume for the slices; the address on stdout.
        out_path = os.path.join(work, "view.out")
        view = subprocess.Popen(
            [ddm, "view", session, "--server", address, "--volume",
             os.path.join(work, "balls.nii.gz"), "--listen", f"127.0.0.1:{free_port()}"],
            stdout=open(out_path, "w"), stderr=subprocess.DEVNULL, env=env)
        procs.append(view)

        def url():
            m = re.search(r"(http://\S+)", open(out_path).read())
            return m and m.group(1)

        page = wait_for(url, 60, "the viewer's address")
        err_path = out_path
        print(f"viewer_test: {page}")
        target = ",".join(balls[1][:3])
        rc = subprocess.run(["node", os.path.join(HERE, "viewer_page_test.mjs"), page, screenshot,
                             target], timeout=400, env=env).returncode
        if rc != 0:
            print(open(err_path).read()[-2000:])
            sys.exit(f"viewer_test: the page's checks failed (exit {rc})")
        # The server agrees: the click's seed is in the session's request, and two components.
        result_dir = os.path.join(work, "result")
        subprocess.run([ddm, "result", session, "--server", address, "--out", result_dir],
                       check=True, capture_output=True, env=env)
        summary = json.load(open(os.path.join(result_dir, "summary.json")))
        text = json.dumps(summary)
        assert '"components": 2' in text, text[:2000]
        show = subprocess.run([ddm, "sessions", "show", session, "--server", address],
                              check=True, capture_output=True, text=True).stdout
        assert re.search(r"revision [1-9]", show), show
        print("viewer_test: the server has the click's seed (label 1: 2 components)")
        subprocess.run([ddm, "sessions", "cancel", session, "--server", address], check=True,
                       capture_output=True)
        # `ddm segment --view` serves the same page for its own session.
        err = os.path.join(work, "segment_view.err")
        quick = subprocess.Popen(
            [ddm, "segment", "--server", address, "--volume", os.path.join(work, "balls.nii.gz"),
             "--seed", seed, "--max_iterations", "5", "--out", os.path.join(work, "quick"),
             "--view", "--listen", f"127.0.0.1:{free_port()}", "--quiet"],
            stderr=open(err, "w"), env=env)
        procs.append(quick)
        address_and_key = wait_for(
            lambda: re.search(r"live view at (http://[^/]+)/\?key=(\w+)", open(err).read()), 60,
            "segment --view's address")
        base, key = address_and_key.group(1), address_and_key.group(2)
        html = urllib.request.urlopen(base + "/", timeout=30).read().decode()
        assert "<title>ddm view</title>" in html, html[:200]
        try:
            urllib.request.urlopen(base + "/api/meta", timeout=30)
            raise AssertionError("/api/meta answered without the key")
        except urllib.error.HTTPError as e:
            assert e.code == 403, e
        wait_for(lambda: "stays at" in open(err).read(), 120, "segment --view's run to end")
        meta = json.loads(urllib.request.urlopen(f"{base}/api/meta?key={key}", timeout=30).read())
        assert meta["state"] == "finished" and meta["iteration"] == 5, meta
        print("viewer_test: ddm segment --view serves its session (5 iterations, finished)")
        print("1 passed, 0 failed")
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
