# Sourced by the scripts: where the project-local ONNX Runtime library lives.
ROOT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export ORT_DYLIB_PATH="$ROOT_DIR/.deps/onnxruntime/libonnxruntime.so"
