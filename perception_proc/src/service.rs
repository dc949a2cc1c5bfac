//! The process loop: keeps the newest valid camera frame (held in shared memory, not copied),
//! answers the planner's queries about it, waits a bounded time when a query asks for a frame
//! newer than any it has, and reports its health.

use std::time::Duration;

use bus::ipc::{
    Exit, Flow, IpcError, IpcNode, Publisher, StreamSettings, Subscriber, Wake, await_frame_for,
};
use bus::messages::{
    Frame, PerceptionAnswer, PerceptionRequest, PerceptionResponse, PerceptionStatus, Stage,
};
use bus::services;
use platform::clock::monotonic_ns;
use platform::sd_notify::{self, Watchdog};
use stack_config::StackConfig;

use crate::intake::FrameIntake;
use crate::pipeline::Perception;

/// Resident set size of this process in MiB, from /proc (None where there is no /proc).
pub fn resident_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn refuse(response: &mut PerceptionResponse, request_id: u64, status: PerceptionStatus, why: &str) {
    *response = PerceptionResponse::refusal(request_id, status, why);
}

/// Serves queries until SIGINT/SIGTERM.
pub fn run_service(
    config: &StackConfig,
    perception: &mut Perception,
    report_every: Duration,
) -> Result<(), IpcError> {
    let node = IpcNode::new("perception_proc", StreamSettings::from_config(&config.ipc))?;
    let frames = node.subscriber::<Frame>(services::CAMERA_FRAMES)?;
    let queries =
        node.query_server::<PerceptionRequest, PerceptionResponse>(services::PERCEPTION_QUERY)?;
    let mut answers = node.publisher::<PerceptionAnswer>(services::PERCEPTION_ANSWERS)?;
    let deadline = Duration::from_secs_f64(config.ipc.frame_deadline_ms / 1e3);
    let mut intake = FrameIntake::new((config.ipc.max_frame_age_ms * 1e6) as u64);
    let mut latest = None;
    let mut last_refusal: Option<String> = None;
    let budgets = [
        config.perception.budget_hulk_ms,
        config.perception.budget_loki_ms,
        config.perception.budget_density_ms,
        config.perception.budget_contour_ms,
    ];

    // The models are loaded (`perception` exists) and the query service is up.
    sd_notify::ready_or_log();
    let mut watchdog = Watchdog::from_env();

    let watches = [frames.watch(Some(deadline)), queries.watch(None)];
    let exit = node.run_reactor(&watches, Some(report_every), |wake| {
        // Every wake: frames (30 Hz), the frame deadline (a silent camera), queries, the tick.
        watchdog.tick();
        if let Wake::Ready { events, .. } = &wake
            && events.publisher_died
        {
            say_whether_the_camera_died(&node);
        }
        if let Wake::Tick = wake {
            let s = perception.stats;
            let i = intake.stats;
            tracing::info!(
                "queries {} (errors {}), over budget hulk {} loki {} density {} contour {}; \
                 frames {} (refused {}, camera restarts {}); resident {:.0} MiB{}",
                s.answered,
                s.errors,
                s.over_budget[0],
                s.over_budget[1],
                s.over_budget[2],
                s.over_budget[3],
                i.accepted,
                i.rejected,
                i.camera_restarts,
                resident_mib().unwrap_or(f64::NAN),
                last_refusal
                    .take()
                    .map(|e| format!("; last refusal: {e}"))
                    .unwrap_or_default()
            );
        }
        // Newest valid frame; a refused one is counted and never answered about.
        let mut take_frames = |latest: &mut Option<_>| loop {
            match frames.receive() {
                Ok(Some(sample)) => match intake.accept(&sample, monotonic_ns()) {
                    Ok(()) => *latest = Some(sample),
                    Err(e) => last_refusal = Some(e.to_string()),
                },
                Ok(None) => break,
                Err(e) => {
                    last_refusal = Some(e.to_string());
                    break;
                }
            }
        };
        take_frames(&mut latest);

        let answered = queries.answer_pending(|request, response| {
            answer_query(
                request,
                response,
                &mut latest,
                &frames,
                &mut take_frames,
                perception,
                &budgets,
            );
            tell_the_recorder(&mut answers, request, response);
        });
        if let Err(e) = answered {
            tracing::error!("query service: {e}");
        }
        Flow::Continue
    })?;
    if exit == Exit::Signal {
        tracing::info!("termination requested");
    }
    Ok(())
}

/// Answers one query about the newest frame that fits its selector, waiting for one up to the
/// query's frame wait; a query that cannot be answered gets a refusal that says why.
fn answer_query<F: std::ops::Deref<Target = Frame>>(
    request: &PerceptionRequest,
    response: &mut PerceptionResponse,
    latest: &mut Option<F>,
    frames: &Subscriber<Frame>,
    take_frames: &mut impl FnMut(&mut Option<F>),
    perception: &mut Perception,
    budgets: &[f64; 4],
) {
    let id = request.request_id;
    if let Err((status, why)) = await_frame_for(request, latest, frames, take_frames, "") {
        return refuse(response, id, status, &why);
    }
    let Some(frame) = latest.as_deref() else {
        return refuse(response, id, PerceptionStatus::InternalError, "frame lost");
    };
    perception.answer(request, frame, response);
    for stage in Stage::ALL {
        if response.timings.over_budget(*stage) {
            tracing::warn!(
                "query {id}: {stage:?} took {:.1} ms, over its budget of {:.1} ms",
                response.timings.stage_ns[stage.code() as usize] as f64 / 1e6,
                budgets[stage.code() as usize]
            );
        }
    }
    if response.status != PerceptionStatus::Ok.code() {
        tracing::warn!("query {id} refused: {}", response.error.as_str());
    }
}

/// Publishes an answered query for record_proc. Nobody listening costs a copy; a failure is
/// said and never fails the query.
fn tell_the_recorder(
    answers: &mut Publisher<PerceptionAnswer>,
    request: &PerceptionRequest,
    response: &PerceptionResponse,
) {
    let answer = PerceptionAnswer {
        request: *request,
        response: *response,
        answered_ns: monotonic_ns(),
    };
    if let Err(e) = answers.publish_copy(answer) {
        tracing::warn!("answers stream: {e}");
    }
}

/// The node name camera_proc's publisher lives on.
const CAMERA_NODE: &str = "camera_proc";

/// A "publisher died" event on the frame stream follows the cleanup of any dead node that had
/// a port on it (a killed planner too): the camera died only if its node is gone.
fn say_whether_the_camera_died(node: &IpcNode) {
    match node.node_alive(CAMERA_NODE) {
        Ok(true) => tracing::debug!(
            "a process on the frame stream died (not the camera: {CAMERA_NODE} is alive)"
        ),
        Ok(false) => tracing::warn!("the camera process died; waiting for a new one"),
        Err(e) => tracing::warn!("a process on the frame stream died; the node list: {e}"),
    }
}
