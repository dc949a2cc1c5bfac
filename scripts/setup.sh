#!/usr/bin/env bash
# Idempotent setup of everything the stack needs on a fresh Debian 12 machine:
#   - system packages (apt-get): OpenCV, clang/libclang (bindgen for iceoryx2 and opencv)
#   - the ONNX Runtime shared library, taken out of the pinned PyPI `onnxruntime` wheel into .deps/
#   - with --training: a Python virtual environment in .deps/venv with the pinned training
#     packages of training/requirements.txt (PyTorch, ONNX, ONNX Runtime), from PyPI
# Nothing is downloaded from anywhere but the package registries.
#
# .deps/ is shared by every clone of this machine's user: in a clone without one it is a link to
# $UNTANGLE_DEPS (default ~/.cache/untangle/deps), so a fresh clone (CI's, say) finds PyTorch
# installed rather than downloading and unpacking 5.6 GB again, as cargo finds its registry in
# ~/.cargo. What is there is checked as before (the ONNX Runtime version, the requirements'
# digest) and installed again when it differs. A clone whose .deps is a folder of its own keeps it.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ORT_VERSION="1.31.1"
DEPS="$ROOT/.deps"
ORT_DIR="$DEPS/onnxruntime"

log() { echo "[setup] $*"; }

link_shared_deps() {
  local shared="${UNTANGLE_DEPS:-${XDG_CACHE_HOME:-$HOME/.cache}/untangle/deps}"
  if [ -L "$DEPS" ]; then
    mkdir -p "$(readlink "$DEPS")"
  elif [ ! -e "$DEPS" ]; then
    mkdir -p "$shared"
    ln -s "$shared" "$DEPS"
    log ".deps -> $shared (shared by this machine's clones)"
  fi
}

# One setup at a time installs into the shared folder (two clones set up side by side).
lock_deps() {
  exec 9> "$(readlink -f "$DEPS")/.setup.lock"
  flock 9
}

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

install_apt_packages() {
  # libopencv-contrib-dev: OpenCV's aruco module (the camera registration's marker).
  # iproute2: the two-host runs' network namespaces and netem (scripts/two_hosts.sh).
  local wanted=(libopencv-dev libopencv-contrib-dev clang libclang-dev pkg-config systemd iproute2)
  local missing=()
  for p in "${wanted[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -eq 0 ]; then
    log "apt packages present: ${wanted[*]}"
    return
  fi
  log "installing apt packages: ${missing[*]}"
  as_root apt-get update -q
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -q --no-install-recommends "${missing[@]}"
}

install_onnxruntime() {
  local lib="$ORT_DIR/libonnxruntime.so.$ORT_VERSION"
  if [ -f "$lib" ]; then
    log "ONNX Runtime $ORT_VERSION present: $lib"
  else
    log "fetching onnxruntime==$ORT_VERSION wheel from PyPI"
    local tmp
    tmp="$(mktemp -d)"
    python3 -m pip download --quiet --no-deps --only-binary=:all: \
      "onnxruntime==$ORT_VERSION" -d "$tmp"
    local wheel
    wheel="$(ls "$tmp"/onnxruntime-"$ORT_VERSION"-*.whl | head -n1)"
    mkdir -p "$ORT_DIR"
    python3 - "$wheel" "$ORT_DIR" "$ORT_VERSION" <<'PY'
import sys, zipfile, os
wheel, out, ver = sys.argv[1:4]
name = f"onnxruntime/capi/libonnxruntime.so.{ver}"
with zipfile.ZipFile(wheel) as z:
    data = z.read(name)
path = os.path.join(out, f"libonnxruntime.so.{ver}")
with open(path + ".part", "wb") as f:
    f.write(data)
os.replace(path + ".part", path)
PY
    rm -rf "$tmp"
  fi
  ln -sfn "libonnxruntime.so.$ORT_VERSION" "$ORT_DIR/libonnxruntime.so"
  ln -sfn "libonnxruntime.so.$ORT_VERSION" "$ORT_DIR/libonnxruntime.so.1"
}

# The training packages take ~5.6 GB installed (PyTorch's PyPI wheel carries its CUDA libraries)
# and their downloads more while pip unpacks them: say so before pip fails half way with ENOSPC.
warn_if_short_of_disk() {
  local dir="$1" want_gb="$2" free_gb
  mkdir -p "$dir"
  free_gb=$(( $(df --output=avail -k "$dir" | tail -1) / 1024 / 1024 ))
  if [ "$free_gb" -lt "$want_gb" ]; then
    log "warning: $free_gb GB free under $dir; the training packages need about $want_gb GB while they install"
  fi
}

install_training_python() {
  # By its real path: a venv records where it was made, and the link's clone may go.
  local venv
  venv="$(readlink -f "$DEPS")/venv"
  local req="$ROOT/training/requirements.txt"
  local stamp="$venv/.requirements.sha256"
  local want
  want="$(sha256sum "$req" | cut -d' ' -f1)"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    log "training packages present: $venv"
    return
  fi
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  warn_if_short_of_disk "$DEPS" 9
  log "installing training packages from PyPI into $venv (PyTorch is large: minutes)"
  # No wheel cache: PyTorch's wheels with their CUDA libraries take ~3 GB more in ~/.cache/pip,
  # and a second install on this machine reuses the venv, not the cache.
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-cache-dir -r "$req"
  echo "$want" > "$stamp"
}

TRAINING=0
for arg in "$@"; do
  case "$arg" in
    --training) TRAINING=1 ;;
    *) echo "usage: setup.sh [--training]" >&2; exit 2 ;;
  esac
done

install_apt_packages
link_shared_deps
lock_deps
install_onnxruntime
if [ "$TRAINING" -eq 1 ]; then install_training_python; fi
log "done (ORT_DYLIB_PATH=$ORT_DIR/libonnxruntime.so)"
