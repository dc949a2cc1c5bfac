//! The three learned models in ONNX Runtime: loaded once at start, each checked against the
//! interface the stack was built for (names, element type, shapes) and run once on a blank input,
//! so a missing, corrupt or mismatched file stops the process at start, never at the first query.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::{Environment, GlobalThreadPoolOptions};

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::{TensorElementType, TensorRef, ValueType};

use bus::messages::{FRAME_HEIGHT, FRAME_WIDTH};
use stack_config::Device;

/// Side of a LOKI crop, frame pixels (the paper's 60 x 60, fed to the network unscaled).
pub const CROP_PX: usize = 60;
const H: i64 = FRAME_HEIGHT as i64;
const W: i64 = FRAME_WIDTH as i64;
const C: i64 = CROP_PX as i64;

/// What a model file must look like: one float input and named float outputs; -1 is the batch.
struct Interface {
    file: &'static str,
    input: (&'static str, [i64; 4]),
    outputs: &'static [(&'static str, &'static [i64])],
}

const HULK: Interface = Interface {
    file: "hulk.onnx",
    input: ("image", [-1, 3, H, W]),
    outputs: &[("heatmaps", &[-1, 4, H, W])],
};
const LOKI: Interface = Interface {
    file: "loki.onnx",
    input: ("crop", [-1, 3, C, C]),
    outputs: &[("angle", &[-1, 2]), ("offset_heatmap", &[-1, 1, C, C])],
};
const SPIDERMAN: Interface = Interface {
    file: "spiderman.onnx",
    input: ("image", [-1, 3, H, W]),
    outputs: &[("score", &[-1])],
};

/// The model files a models folder holds, in the order HULK, LOKI, SPiDERMan.
pub const MODEL_FILES: [&str; 3] = [HULK.file, LOKI.file, SPIDERMAN.file];

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(
        "ONNX Runtime library not found (looked at {looked:?}): run scripts/setup.sh, or set ORT_DYLIB_PATH"
    )]
    RuntimeMissing { looked: Vec<PathBuf> },
    #[error("ONNX Runtime library {path}: {detail}")]
    Runtime { path: PathBuf, detail: String },
    #[error("model file {path} does not exist (train or copy the models: see models/README.md)")]
    Missing { path: PathBuf },
    #[error("model file {path} cannot be loaded (corrupt or not ONNX?): {detail}")]
    Corrupt { path: PathBuf, detail: String },
    #[error("model file {path} does not have the interface this stack expects: {detail}")]
    Mismatch { path: PathBuf, detail: String },
    #[error("{model} failed to run: {detail}")]
    Run { model: &'static str, detail: String },
    /// The execution provider asked for would not take the session (no GPU, no CUDA libraries).
    #[error("model file {path}: the CUDA execution provider refused it: {detail}")]
    Device { path: PathBuf, detail: String },
}

/// Whether this ONNX Runtime library can run CUDA at all; Err says why not, as the one line
/// perception logs before it runs on the CPU.
fn cuda_available() -> Result<(), String> {
    use ort::ep::ExecutionProvider;
    match ort::ep::CUDA::is_available() {
        Ok(true) => Ok(()),
        Ok(false) => Err(
            "perception.device = \"cuda\": this ONNX Runtime library has no CUDA \
             execution provider (the PyPI `onnxruntime` wheel's is the CPU build; a GPU host needs \
             `onnxruntime-gpu`'s, with CUDA and cuDNN): running on the CPU"
                .into(),
        ),
        Err(e) => Err(format!(
            "perception.device = \"cuda\": ONNX Runtime cannot tell its execution providers \
             ({e}): running on the CPU"
        )),
    }
}

/// Where the ONNX Runtime library is: ORT_DYLIB_PATH, else beside the executable, else the
/// project-local copy that scripts/setup.sh makes.
pub fn find_runtime_library() -> Result<PathBuf, ModelError> {
    let mut looked = Vec::new();
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        if p.is_file() {
            return Ok(p);
        }
        looked.push(p);
    }
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        looked.push(dir.join("libonnxruntime.so"));
    }
    looked.push(PathBuf::from(".deps/onnxruntime/libonnxruntime.so"));
    // Tests and benches run from their crate's folder: the workspace root is one up.
    looked.push(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../.deps/onnxruntime/libonnxruntime.so"
    )));
    match looked.iter().skip(1).find(|p| p.is_file()) {
        Some(p) => Ok(p.clone()),
        None => Err(ModelError::RuntimeMissing { looked }),
    }
}

/// The HULK, LOKI and SPiDERMan sessions.
pub struct Models {
    hulk: Session,
    loki: Session,
    spiderman: Session,
    pub threads: usize,
    /// Where the sessions run.
    pub device: Device,
    /// Why they run on the CPU though `perception.device` asked for CUDA (one line, for the
    /// log); None when they run where asked.
    pub fallback: Option<String>,
}

impl Models {
    /// Loads and checks the three models in `dir` on the CPU, with `threads` intra-op threads.
    pub fn load(dir: &Path, threads: usize) -> Result<Self, ModelError> {
        Self::load_on(dir, threads, Device::Cpu)
    }

    /// Loads and checks the three models in `dir` on `device`: CUDA where this ONNX Runtime
    /// library has its execution provider and a GPU takes every session, else the CPU, saying
    /// why in `fallback`.
    pub fn load_on(dir: &Path, threads: usize, device: Device) -> Result<Self, ModelError> {
        let env = runtime(threads)?;
        let (mut device, mut fallback) = (device, None);
        if device == Device::Cuda
            && let Err(why) = cuda_available()
        {
            (device, fallback) = (Device::Cpu, Some(why));
        }
        let open_all = |device| -> Result<[Session; 3], ModelError> {
            Ok([
                open(env, dir, &HULK, device)?,
                open(env, dir, &LOKI, device)?,
                open(env, dir, &SPIDERMAN, device)?,
            ])
        };
        let sessions = match open_all(device) {
            Err(ModelError::Device { path, detail }) => {
                device = Device::Cpu;
                fallback = Some(format!(
                    "perception.device = \"cuda\": CUDA refused {}: {detail}; running on the CPU",
                    path.display()
                ));
                open_all(device)?
            }
            other => other?,
        };
        let [hulk, loki, spiderman] = sessions;
        let mut models = Self {
            hulk,
            loki,
            spiderman,
            threads,
            device,
            fallback,
        };
        // One run each on a blank input: a file that parses but cannot execute fails here.
        let frame = vec![0.0f32; (3 * H * W) as usize];
        let crop = vec![0.0f32; 3 * CROP_PX * CROP_PX];
        models.hulk(&frame, |_| ())?;
        models.loki(&crop, 1, |_, _| ())?;
        models.spiderman(&frame, 1, |_| ())?;
        Ok(models)
    }

    /// Runs HULK on one normalised frame [3, 480, 640]; `read` gets the logits [4, 480, 640].
    pub fn hulk<R>(
        &mut self,
        frame: &[f32],
        read: impl FnOnce(&[f32]) -> R,
    ) -> Result<R, ModelError> {
        run(&mut self.hulk, &HULK, frame, 1, |out| read(out[0]))
    }

    /// Runs LOKI on `n` normalised crops [n, 3, 60, 60] as one batch; `read` gets the angle
    /// vectors [n, 2] and the offset logits [n, 1, 60, 60].
    pub fn loki<R>(
        &mut self,
        crops: &[f32],
        n: usize,
        read: impl FnOnce(&[f32], &[f32]) -> R,
    ) -> Result<R, ModelError> {
        run(&mut self.loki, &LOKI, crops, n, |out| read(out[0], out[1]))
    }

    /// Runs SPiDERMan on `n` normalised frames; `read` gets the `n` density scores.
    pub fn spiderman<R>(
        &mut self,
        frames: &[f32],
        n: usize,
        read: impl FnOnce(&[f32]) -> R,
    ) -> Result<R, ModelError> {
        run(&mut self.spiderman, &SPIDERMAN, frames, n, |out| {
            read(out[0])
        })
    }
}

/// Loads the shared library and builds the environment once per process (ort keeps both for the
/// process's lifetime; every session is built in it). The environment owns one intra-op thread
/// pool of `threads` threads that all sessions share: three sessions run one after another, and
/// a pool of its own per session would still be spinning from its run while the next model's
/// pool wants the same cores. The first call's `threads` holds for the process.
pub fn runtime(threads: usize) -> Result<&'static Environment, ModelError> {
    static ENV: OnceLock<Result<Environment, (PathBuf, String)>> = OnceLock::new();
    let path = find_runtime_library()?;
    ENV.get_or_init(|| {
        let fail = |e: &dyn std::fmt::Display| (path.clone(), e.to_string());
        // The library first: ort loads it on its first call, and the pool options are one; made
        // before `init_from`, they would make it look for `libonnxruntime.so` by name alone
        // (and panic where ORT_DYLIB_PATH is unset).
        let builder = ort::init_from(&path).map_err(|e| fail(&e))?;
        let pool = GlobalThreadPoolOptions::default()
            .with_intra_threads(threads)
            .and_then(|p| p.with_inter_threads(1))
            .and_then(|p| p.with_spin_control(true))
            .map_err(|e| fail(&e))?;
        builder
            .with_name("perception_proc")
            .with_global_thread_pool(pool)
            .build()
            .map_err(|e| fail(&e))
    })
    .as_ref()
    .map_err(|(path, detail)| ModelError::Runtime {
        path: path.clone(),
        detail: detail.clone(),
    })
}

fn open(
    env: &Environment,
    dir: &Path,
    interface: &Interface,
    device: Device,
) -> Result<Session, ModelError> {
    let path = dir.join(interface.file);
    if !path.is_file() {
        return Err(ModelError::Missing { path });
    }
    let corrupt = |e: &dyn std::fmt::Display| ModelError::Corrupt {
        path: path.clone(),
        detail: e.to_string(),
    };
    let mut builder = Session::builder(env)
        .and_then(|b| Ok(b.with_optimization_level(GraphOptimizationLevel::All)?))
        .map_err(|e| corrupt(&e))?;
    if device == Device::Cuda {
        builder = builder
            .with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()])
            .map_err(|e| ModelError::Device {
                path: path.clone(),
                detail: e.to_string(),
            })?;
    }
    let session = builder.commit_from_file(&path).map_err(|e| match device {
        Device::Cuda => ModelError::Device {
            path: path.clone(),
            detail: e.to_string(),
        },
        Device::Cpu => corrupt(&e),
    })?;
    check_interface(&session, interface).map_err(|detail| ModelError::Mismatch {
        path: path.clone(),
        detail,
    })?;
    Ok(session)
}

fn check_interface(session: &Session, interface: &Interface) -> Result<(), String> {
    let inputs = session.inputs();
    let (name, dims) = interface.input;
    if inputs.len() != 1 || inputs[0].name() != name {
        let names: Vec<&str> = inputs.iter().map(|i| i.name()).collect();
        return Err(format!("inputs {names:?}, expected exactly [\"{name}\"]"));
    }
    check_tensor(name, inputs[0].dtype(), &dims)?;
    for (name, dims) in interface.outputs {
        match session.outputs().iter().find(|o| o.name() == *name) {
            Some(o) => check_tensor(name, o.dtype(), dims)?,
            None => return Err(format!("no output named \"{name}\"")),
        }
    }
    Ok(())
}

fn check_tensor(name: &str, dtype: &ValueType, want: &[i64]) -> Result<(), String> {
    let ValueType::Tensor { ty, shape, .. } = dtype else {
        return Err(format!("\"{name}\" is not a tensor"));
    };
    if *ty != TensorElementType::Float32 {
        return Err(format!("\"{name}\" holds {ty:?}, expected float32"));
    }
    // A fixed dimension must match; the batch (-1 here) may be dynamic or fixed in the file.
    let ok = shape.len() == want.len()
        && shape
            .iter()
            .zip(want)
            .all(|(&got, &w)| w == -1 || got == w || got == -1);
    if !ok {
        return Err(format!(
            "\"{name}\" has shape {shape:?}, expected {want:?} (-1: any)"
        ));
    }
    Ok(())
}

/// Runs `session` on a batch of `n` inputs and hands each declared output, as a flat slice of
/// its expected length, to `read`; an output of another size is an error, not a panic.
fn run<R>(
    session: &mut Session,
    interface: &Interface,
    input: &[f32],
    n: usize,
    read: impl FnOnce(&[&[f32]]) -> R,
) -> Result<R, ModelError> {
    let model = interface.file;
    let fail = |detail: String| ModelError::Run { model, detail };
    let [_, c, h, w] = interface.input.1;
    let per_item = (c * h * w) as usize;
    if n == 0 || input.len() != n * per_item {
        return Err(fail(format!(
            "input of {} floats for a batch of {n} (expected {})",
            input.len(),
            n * per_item
        )));
    }
    let shape = [n, c as usize, h as usize, w as usize];
    let tensor = TensorRef::from_array_view((shape, input)).map_err(|e| fail(e.to_string()))?;
    let outputs = session
        .run(ort::inputs![interface.input.0 => tensor])
        .map_err(|e| fail(e.to_string()))?;
    let mut slices: Vec<&[f32]> = Vec::with_capacity(interface.outputs.len());
    for (name, dims) in interface.outputs {
        let value = outputs
            .get(*name)
            .ok_or_else(|| fail(format!("no output \"{name}\"")))?;
        let (_, data) = value
            .try_extract_tensor::<f32>()
            .map_err(|e| fail(format!("output \"{name}\": {e}")))?;
        let expected: usize = n * dims[1..].iter().product::<i64>() as usize;
        if data.len() != expected {
            return Err(fail(format!(
                "output \"{name}\" holds {} floats, expected {expected}",
                data.len()
            )));
        }
        slices.push(data);
    }
    Ok(read(&slices))
}
