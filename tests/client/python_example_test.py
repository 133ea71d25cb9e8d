"""The Python package against a real ddm-server process: installed with pip into a venv (made
with --system-site-packages: Debian's grpcio, protobuf and numpy; nothing downloaded), its
example segments a phantom, and its API gives numpy results on the volume's grid, keeps label
names with the session, answers a second upload of the same array from the store, steers the
session (EditSession: pause, parameters, a refused rewind), and raises DdmError naming the field
for a bad parameter.

    python_example_test.py DDM_SERVER PACKAGE_DIR PROTO_DIR WORKDIR
"""
import os
import re
import shutil
import subprocess
import sys
import textwrap
import time

API_CHECK = textwrap.dedent("""
    import sys
    import numpy as np
    import grpc
    from ddm_client import Client, DdmError, Seed
    n = 24
    k, j, i = np.indices((n, n, n), dtype=float)
    ball = ((i - 12) ** 2 + (j - 11) ** 2 + (k - 10) ** 2 < 36).astype(np.int32)
    image = np.where(ball == 1, 200.0, 50.0)
    with Client(sys.argv[1]) as ddm:
        first = ddm.upload_array(image, spacing=(1.0, 1.0, 2.0), origin=(-5.0, 3.0, 7.0))
        again = ddm.upload_array(image, spacing=(1.0, 1.0, 2.0), origin=(-5.0, 3.0, 7.0))
        assert again.volume_id == first.volume_id and again.already_stored, (first, again)
        assert not first.already_stored
        assert first.frame.size == (n, n, n) and first.frame.spacing == (1.0, 1.0, 2.0)
        centre = first.frame.index_to_physical((12, 11, 10))
        assert np.allclose(centre, (7.0, 14.0, 27.0)), centre
        result = ddm.segment(first, [Seed(tuple(centre), 3.0, 1)], label_names={1: "ball"},
                             parameters={"convergence": {"max_iterations": 120}})
        assert result.labels.shape == (n, n, n) and result.labels.dtype == np.int32
        inside = result.labels[ball == 1]
        assert (inside == 1).mean() > 0.9, (inside == 1).mean()
        assert (result.labels[ball == 0] == 1).mean() < 0.05
        assert result.mesh.points.shape[1] == 3 and len(result.mesh.points) > 100
        assert result.mesh.triangles.max() < len(result.mesh.points)
        assert result.stats[0].label == 1 and result.stats[0].volume_mm3 > 0
        names = [d.name for s in ddm.sessions() if s.session_id == result.session_id
                 for d in s.request.label_descriptions]
        assert names == ["ball"], names
        # Steering it: each edit is one revision; a bad one names its field.
        sid = result.session_id
        assert ddm.pause(sid).revision == 1
        r = ddm.set_parameters(sid, {"forces": {"curvatureWeight": 0.3}})
        assert r.revision == 2, r
        assert abs(r.session.request.parameters.forces.curvature_weight - 0.3) < 1e-12, r
        try:
            ddm.rewind(sid, 100000)
            raise AssertionError("a rewind past the ring was accepted")
        except DdmError as e:
            assert e.code == grpc.StatusCode.INVALID_ARGUMENT, e
            assert "edits[0].rewind.iteration" in e.message, e
        try:
            ddm.create_session(first, [Seed(tuple(centre), 3.0)], parameters={"step": 5})
            raise AssertionError("a step of 5 was accepted")
        except DdmError as e:
            assert e.code == grpc.StatusCode.INVALID_ARGUMENT and "parameters.step" in e.message, e
    print("api ok")
""")


def main():
    server_bin, package, proto, work = sys.argv[1:5]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    # The package is built from a copy (pip builds in its tree), its stubs from PROTO_DIR.
    source = os.path.join(work, "package")
    shutil.copytree(package, source, ignore=shutil.ignore_patterns("build", "*.egg-info",
                                                                   "__pycache__"))
    venv = os.path.join(work, "venv")
    subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", venv],
                   check=True, timeout=120)
    python = os.path.join(venv, "bin", "python")
    env = dict(os.environ, DDM_PROTO_DIR=proto)
    install = subprocess.run([python, "-m", "pip", "install", "--no-index", "--no-build-isolation",
                              source], capture_output=True, text=True, timeout=300, env=env,
                             check=False)
    if install.returncode != 0:
        sys.stderr.write(install.stdout + install.stderr)
        print("pip install of the package failed", file=sys.stderr)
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
            address = "127.0.0.1:" + f.read().strip()
        # The example, run from outside the source tree: it imports the installed package.
        example = os.path.join(source, "examples", "segment_phantom.py")
        run = subprocess.run([python, example, "--server", address], capture_output=True,
                             text=True, timeout=240, check=False, cwd=work)
        sys.stdout.write(run.stdout)
        sys.stderr.write(run.stderr)
        if run.returncode != 0:
            print("the example failed", file=sys.stderr)
            return 1
        # A busy client may skip early snapshots (it gets the latest one): any evolved iteration.
        streamed = re.search(r"^iteration [1-9][0-9]* ", run.stdout, re.M)
        if "final: finished" not in run.stdout or not streamed:
            print("the example did not stream a finished session", file=sys.stderr)
            return 1
        api = subprocess.run([python, "-c", API_CHECK, address], capture_output=True, text=True,
                             timeout=240, check=False, cwd=work)
        sys.stdout.write(api.stdout)
        sys.stderr.write(api.stderr)
        if api.returncode != 0 or "api ok" not in api.stdout:
            print("the API check failed", file=sys.stderr)
            return 1
        return 0
    finally:
        server.terminate()
        server.wait(timeout=30)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
