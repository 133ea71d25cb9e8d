#!/usr/bin/env bash
# The main job, end to end on this machine: starts ddm-server on loopback, generates the
# linked-tori phantom, segments it with `ddm segment` (progress on the terminal), reports Dice
# against the phantom's truth, says where the outputs are, and stops the server.
# Usage: deploy/demo.sh [OUT_DIR]   (default: ./ddm_demo; needs the release build)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${root}/build/release"
out="${1:-ddm_demo}"
for b in "${bin}/server/ddm-server" "${bin}/client/ddm"; do
  if [ ! -x "${b}" ]; then
    echo "demo: ${b} is missing; build first: cmake --preset release && cmake --build --preset release" >&2
    exit 1
  fi
done
mkdir -p "${out}"
work="$(mktemp -d)"
server_pid=""
cleanup() {
  if [ -n "${server_pid}" ]; then
    kill -TERM "${server_pid}" 2>/dev/null || true
    wait "${server_pid}" 2>/dev/null || true
  fi
  rm -rf "${work}"
}
trap cleanup EXIT

"${bin}/server/ddm-server" --listen=127.0.0.1:0 --port_file="${work}/port" \
  --data_dir="${work}/data" 2>"${work}/server.log" &
server_pid=$!
for _ in $(seq 1 200); do
  [ -s "${work}/port" ] && break
  sleep 0.05
done
if [ ! -s "${work}/port" ]; then
  echo "demo: ddm-server did not start:" >&2
  cat "${work}/server.log" >&2
  exit 1
fi
server="127.0.0.1:$(cat "${work}/port")"
echo "demo: ddm-server is serving on ${server}"

"${bin}/client/ddm" phantom tori --size 96 --out "${out}/phantom.nii.gz"
# One seed at the centre grows into two linked tori (a split and a genus change), default flags:
# a coarse level at 3 mm finds the shape, the final one at 1.5 mm (1.5 voxels) fits it. (The
# volume's copy for ParaView, --paraview_volume, is not a default: here it shows the scene.)
"${bin}/client/ddm" segment --server "${server}" --volume "${out}/phantom.nii.gz" \
  --seed 47.5,47.5,47.5,14,1 --label tori:1:#ff8c00 --truth "${out}/phantom_truth.nii.gz" \
  --paraview_volume --out "${out}"

echo "demo: outputs in ${out}/ — ParaView: File > Load State scene.pvsm (the evolution on the"
echo "demo: volume's slices; or open evolution.pvd, final.vtp); 3D Slicer: load phantom.nii.gz and"
echo "demo: labels.nii.gz (as a segmentation, colours in labels.ctbl); ITK-SNAP: phantom.nii.gz"
echo "demo: with labels.nii.gz and labels_itksnap.txt; overlay_{axial,coronal,sagittal}.png and"
echo "demo: montage.png (patient planes, radiological convention); summary.json."
