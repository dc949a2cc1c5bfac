//! A missing, corrupt or mismatched model file, or one whose output is NaN, stops or refuses
//! with a message that says which file and what is wrong: at start, never at the first query.

use crate::common;

use std::path::Path;
use std::process::Command;

use bus::messages::{PerceptionRequest, PerceptionResponse, PerceptionStatus};
use sim::knots::Tier;

use perception_proc::Perception;

const FILES: [&str; 4] = [
    "hulk.onnx",
    "loki.onnx",
    "spiderman.onnx",
    "spiderman_ref.png",
];

/// A copy of the shipped models in a fresh folder, for one test to break.
fn models_copy(name: &str) -> test_support::TempDir {
    let dir = test_support::temp_dir(&format!("perception_models_{name}"));
    for f in FILES {
        std::fs::copy(common::root().join("models").join(f), dir.path().join(f)).unwrap();
    }
    dir
}

fn start_error(dir: &Path) -> String {
    let mut config = common::config("t_startup");
    config.perception.models_dir = dir.to_string_lossy().into_owned();
    match Perception::start(&config) {
        Ok(_) => panic!("started with broken models in {}", dir.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn missing_model_is_named() {
    let dir = models_copy("missing");
    std::fs::remove_file(dir.path().join("loki.onnx")).unwrap();
    let e = start_error(dir.path());
    assert!(
        e.contains("loki.onnx") && e.contains("does not exist"),
        "{e}"
    );
}

#[test]
fn corrupt_model_is_named() {
    let dir = models_copy("corrupt");
    let bytes = std::fs::read(dir.path().join("spiderman.onnx")).unwrap();
    std::fs::write(dir.path().join("spiderman.onnx"), &bytes[..bytes.len() / 3]).unwrap();
    let e = start_error(dir.path());
    assert!(
        e.contains("spiderman.onnx") && e.contains("cannot be loaded"),
        "{e}"
    );
}

#[test]
fn mismatched_model_is_named() {
    let dir = models_copy("mismatch");
    // LOKI where HULK should be: its input is a 60 x 60 crop, not a frame.
    std::fs::copy(dir.path().join("loki.onnx"), dir.path().join("hulk.onnx")).unwrap();
    let e = start_error(dir.path());
    assert!(e.contains("hulk.onnx") && e.contains("interface"), "{e}");
}

#[test]
fn missing_reference_image_is_named() {
    let dir = models_copy("noref");
    std::fs::remove_file(dir.path().join("spiderman_ref.png")).unwrap();
    let e = start_error(dir.path());
    assert!(e.contains("spiderman_ref.png"), "{e}");
}

#[test]
fn the_binary_stops_at_start_with_the_message() {
    let dir = models_copy("binary");
    std::fs::remove_file(dir.path().join("hulk.onnx")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_perception_proc"))
        .arg("--models")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot start") && stderr.contains("hulk.onnx"),
        "{stderr}"
    );
}

/// Without ORT_DYLIB_PATH (a shell that did not source scripts/env.sh) the library is found where
/// setup puts it, and loaded from there: it used to panic in ort, which looked for
/// `libonnxruntime.so` by name alone before the path was given.
#[test]
fn without_ort_dylib_path_the_runtime_is_found_and_loaded() {
    let dir = models_copy("no_dylib_path");
    std::fs::remove_file(dir.path().join("hulk.onnx")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_perception_proc"))
        .env_remove("ORT_DYLIB_PATH")
        .arg("--models")
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Past the runtime, to the first model: the missing HULK is what stops it, with its message.
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("cannot start") && stderr.contains("hulk.onnx"),
        "{stderr}"
    );
}

/// A HULK of the right interface whose heatmaps are NaN: sqrt(-1 - |x|), built with the
/// training venv's onnx package.
#[test]
fn nan_model_output_is_an_error_answer() {
    let dir = models_copy("nan");
    let python = common::root().join(".deps/venv/bin/python");
    assert!(
        python.is_file(),
        "run `bash scripts/setup.sh --training` first"
    );
    let script = r#"
import sys, onnx
from onnx import helper, TensorProto as T
x = helper.make_tensor_value_info("image", T.FLOAT, ["N", 3, 480, 640])
y = helper.make_tensor_value_info("heatmaps", T.FLOAT, ["N", 4, 480, 640])
one = helper.make_tensor("one", T.FLOAT, [], [1.0])
nodes = [
    helper.make_node("Slice", ["image", "s", "e", "a"], ["first"]),
    helper.make_node("Concat", ["image", "first"], ["four"], axis=1),
    helper.make_node("Abs", ["four"], ["abs"]),
    helper.make_node("Add", ["abs", "one"], ["pos"]),
    helper.make_node("Neg", ["pos"], ["neg"]),
    helper.make_node("Sqrt", ["neg"], ["heatmaps"]),
]
inits = [one, helper.make_tensor("s", T.INT64, [1], [0]), helper.make_tensor("e", T.INT64, [1], [1]),
         helper.make_tensor("a", T.INT64, [1], [1])]
g = helper.make_graph(nodes, "nan_hulk", [x], [y], inits)
m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
m.ir_version = 8
onnx.checker.check_model(m)
onnx.save(m, sys.argv[1])
"#;
    let status = Command::new(&python)
        .args(["-c", script])
        .arg(dir.path().join("hulk.onnx"))
        .status()
        .unwrap();
    assert!(status.success());
    let mut config = common::config("t_nan");
    config.perception.models_dir = dir.path().to_string_lossy().into_owned();
    let mut perception = Perception::start(&config).expect("a NaN model still loads");
    let frame = common::knot_frame(Tier::T1, 7, &config);
    let mut response = PerceptionResponse::default();
    perception.answer(&PerceptionRequest::default(), &frame, &mut response);
    assert_eq!(response.status, PerceptionStatus::ModelOutputInvalid.code());
    assert!(
        response.error.as_str().contains("HULK"),
        "{}",
        response.error.as_str()
    );
}

/// `perception.device = "cuda"` with this machine's ONNX Runtime (the CPU build of the PyPI
/// wheel, no GPU): the models load on the CPU, the reason is one line naming the setting, and
/// perception answers as it does on the CPU.
#[test]
fn cuda_without_its_execution_provider_runs_on_the_cpu_saying_why() {
    let dir = common::root().join("models");
    let cuda = perception_proc::models::Models::load_on(&dir, 1, stack_config::Device::Cuda)
        .expect("loads on the CPU");
    assert_eq!(cuda.device, stack_config::Device::Cpu);
    let why = cuda.fallback.clone().expect("a reason");
    assert!(
        why.starts_with("perception.device = \"cuda\": ") && why.ends_with("running on the CPU"),
        "{why}"
    );
    assert!(!why.contains('\n'), "one line: {why}");
    let cpu = perception_proc::models::Models::load(&dir, 1).unwrap();
    assert_eq!(
        (cpu.device, cpu.fallback),
        (stack_config::Device::Cpu, None)
    );

    let mut config = common::config("t_startup_cuda");
    config.perception.device = stack_config::Device::Cuda;
    let started = Perception::start(&config);
    assert!(
        started.is_ok(),
        "{:?}",
        started.err().map(|e| e.to_string())
    );
}
