"""Training, ONNX export, evaluation and model cards of HULK, LOKI and SPiDERMan for the Rust
perception process; the dataset format is training/DATASETS.md."""
