//! `replay_check RECORDING`: reruns perception offline on a recording's perceived frames (the
//! frames the live perception answered about, record_proc's `/camera/perceived`) and compares
//! its keypoints with the ones the live run answered (`/perception/answers`). Exits 0 when every
//! answered frame gives the same keypoints, 1 when one differs or nothing could be compared.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use bus::messages::{FRAME_BYTES, Frame, FrameOrigin, PerceptionRequest, PerceptionResponse};
use clap::Parser;
use foxglove::Decode;
use foxglove::messages::CompressedImage;
use mcap::read::Options;
use perception_proc::Perception;
use platform::clock::monotonic_ns;
use stack_config::cli::ConfigArgs;

/// Largest difference allowed between a replayed and a recorded keypoint, in pixels: the
/// recording carries them as JSON numbers of f32 values, nothing more is lost.
const TOLERANCE_PX: f64 = 1e-3;

#[derive(Parser)]
#[command(name = "replay_check")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// A recording written by record_proc (a cut one is read up to its last complete chunk)
    #[arg(value_name = "RECORDING")]
    recording: PathBuf,
}

struct Recorded {
    /// log time -> PNG of the frame perception answered about.
    frames: BTreeMap<u64, Vec<u8>>,
    /// (log time, the answer as recorded) of the answers with status Ok.
    answers: Vec<(u64, serde_json::Value)>,
}

fn read_recording(path: &std::path::Path) -> Result<Recorded, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let stream = mcap::MessageStream::new_with_options(&bytes, Options::IgnoreEndMagic.into())
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut recorded = Recorded {
        frames: BTreeMap::new(),
        answers: vec![],
    };
    for message in stream {
        let Ok(message) = message else {
            break; // a cut last chunk: what came before it stands
        };
        match message.channel.topic.as_str() {
            "/camera/perceived" => {
                let image = CompressedImage::decode(&message.data[..])
                    .map_err(|e| format!("a perceived frame: {e}"))?;
                recorded
                    .frames
                    .insert(message.log_time, image.data.to_vec());
            }
            "/perception/answers" => {
                let answer: serde_json::Value =
                    serde_json::from_slice(&message.data).map_err(|e| format!("an answer: {e}"))?;
                if answer["status"] == "Ok" {
                    recorded.answers.push((message.log_time, answer));
                }
            }
            _ => {}
        }
    }
    Ok(recorded)
}

fn frame_of(png: &[u8], frame: &mut Frame) -> Result<(), String> {
    let decoder = png::Decoder::new(std::io::Cursor::new(png));
    let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
    if reader.output_buffer_size() != FRAME_BYTES {
        return Err(format!(
            "{} bytes, not a 640x480 RGB frame",
            reader.output_buffer_size()
        ));
    }
    reader
        .next_frame(&mut frame.pixels)
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// The largest keypoint difference, in pixels, between the replayed and the recorded answer.
fn keypoint_difference(replayed: &PerceptionResponse, recorded: &serde_json::Value) -> f64 {
    let mut worst: f64 = 0.0;
    for (i, k) in replayed.keypoints.iter().enumerate() {
        let r = &recorded["keypoints"][i];
        let (Some(x), Some(y)) = (r["x"].as_f64(), r["y"].as_f64()) else {
            return f64::INFINITY;
        };
        worst = worst
            .max((k.point.x as f64 - x).abs())
            .max((k.point.y as f64 - y).abs());
    }
    worst
}

fn main() -> ExitCode {
    platform::log::init("replay_check");
    let args: Args = match stack_config::cli::parse_or_exit("replay_check") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    let recorded = match read_recording(&args.recording) {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let mut perception = match Perception::start(&config) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("cannot start perception: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut frame = Frame::boxed_blank();
    let (mut compared, mut differing, mut worst) = (0, 0, 0.0f64);
    for (log_time, answer) in &recorded.answers {
        let Some(png) = recorded.frames.get(log_time) else {
            continue;
        };
        if let Err(e) = frame_of(png, &mut frame) {
            tracing::error!("the perceived frame at {log_time}: {e}");
            return ExitCode::FAILURE;
        }
        frame.set_header(
            answer["frame_seq"].as_u64().unwrap_or(0),
            monotonic_ns(),
            FrameOrigin::Replay,
        );
        let request = PerceptionRequest {
            request_id: answer["request_id"].as_u64().unwrap_or(0),
            episode_id: answer["episode_id"].as_u64().unwrap_or(0),
            refine_mask: answer["refine_mask"].as_u64().unwrap_or(0) as u32,
            ..Default::default()
        };
        let mut response = PerceptionResponse::default();
        perception.answer(&request, &frame, &mut response);
        let diff = keypoint_difference(&response, answer);
        compared += 1;
        worst = worst.max(diff);
        if diff > TOLERANCE_PX {
            differing += 1;
            tracing::error!(
                "query {}: replayed keypoints differ from the live run's by {diff:.4} px",
                request.request_id
            );
        }
    }
    println!(
        "replay_check: {compared} answered frames replayed through perception ({} answers, {} \
         perceived frames recorded); keypoints {} (largest difference {worst:.2e} px)",
        recorded.answers.len(),
        recorded.frames.len(),
        if differing == 0 {
            "identical to the live run's".to_string()
        } else {
            format!("differ on {differing}")
        }
    );
    if compared == 0 || differing > 0 {
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}
