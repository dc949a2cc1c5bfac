//! The robot PC's gateway: the planner's perception queries served in perception_proc's place,
//! each carried over Zenoh to the perception PC with the one frame it names (the frame this PC's
//! camera took, found as perception_proc would find it), the answer handed back. A query the
//! link cannot carry before the planner would give up on it is refused with the reason (status
//! `Unreachable`), and the planner asks again: one answer per query, never a silent loss.

use std::ops::Deref;
use std::time::{Duration, Instant};

use bus::ipc::{Exit, Flow, IpcNode, StreamSettings, Subscriber, Wake, await_frame_for};
use bus::messages::{Frame, PerceptionRequest, PerceptionResponse, PerceptionStatus};
use bus::services;
use platform::clock::monotonic_ns;
use platform::sd_notify::{self, Watchdog};
use stack_config::{FrameCoding, StackConfig};
use zenoh::Wait;

use crate::GatewayError;
use crate::link::{self, Side};
use gateway_wire::envelope::{decode_answer, encode_query};

/// The planner waits its frame wait plus this for an answer (`LivePerceiver`); the gateway
/// answers a little before, so that its refusal, not the planner's timeout, says why.
const PLANNER_MARGIN: Duration = Duration::from_secs(3);
const ANSWER_BEFORE: Duration = Duration::from_millis(300);
/// Between two tries while the perception PC is not reachable.
const RETRY_AFTER: Duration = Duration::from_millis(200);
const REPORT_EVERY: Duration = Duration::from_secs(5);

/// What the gateway did, said every few seconds and at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub queries: u64,
    pub answered: u64,
    /// Refused: the perception PC did not answer in time.
    pub unreachable: u64,
    /// Refused: no frame the query names came from this PC's camera.
    pub no_frame: u64,
    /// Sends of a query after the first (the link down, or no answer yet).
    pub resent: u64,
    /// Query bytes handed to Zenoh, resends included (with no route to the perception PC,
    /// Zenoh drops them there).
    pub bytes_offered: u64,
}

/// The link to the perception PC.
struct Link {
    session: zenoh::Session,
    key: String,
    coding: FrameCoding,
    address: String,
}

/// Serves queries until SIGINT/SIGTERM.
pub fn run(config: &StackConfig) -> Result<(), GatewayError> {
    let node = IpcNode::new("robot_gateway", StreamSettings::from_config(&config.ipc))?;
    let frames = node.subscriber::<Frame>(services::CAMERA_FRAMES)?;
    let queries =
        node.query_server::<PerceptionRequest, PerceptionResponse>(services::PERCEPTION_QUERY)?;
    let link = Link {
        session: link::open(Side::Robot, &config.hosts)?,
        key: link::query_key(&config.ipc.namespace),
        coding: config.hosts.frames,
        address: format!("tcp/{}", config.hosts.perception_address),
    };
    tracing::info!(
        "carrying perception queries to the perception PC at {} ({:?} frames)",
        link.address,
        link.coding
    );
    sd_notify::ready_or_log();
    let mut watchdog = Watchdog::from_env();
    let mut counts = Counts::default();
    let mut latest = None;
    let mut take_frames = |latest: &mut Option<_>| {
        while let Ok(Some(sample)) = frames.receive() {
            if sample.validate_layout().is_ok() {
                *latest = Some(sample);
            }
        }
    };
    let watches = [frames.watch(None), queries.watch(None)];
    let exit = node.run_reactor(&watches, Some(REPORT_EVERY), |wake| {
        watchdog.tick();
        if let Wake::Tick = wake {
            say(&counts);
        }
        take_frames(&mut latest);
        let answered = queries.answer_pending(|request, response| {
            relay(
                request,
                response,
                (&frames, &mut latest, &mut take_frames),
                &link,
                &mut counts,
            );
            watchdog.tick();
        });
        if let Err(e) = answered {
            tracing::error!("query service: {e}");
        }
        Flow::Continue
    })?;
    if exit == Exit::Signal {
        tracing::info!("termination requested");
    }
    say(&counts);
    Ok(())
}

fn say(c: &Counts) {
    tracing::info!(
        "queries {} (answered {}, refused: perception PC unreachable {}, no frame {}; sent again {}); {:.1} MB handed to Zenoh",
        c.queries,
        c.answered,
        c.unreachable,
        c.no_frame,
        c.resent,
        c.bytes_offered as f64 / 1e6
    );
}

fn refuse(response: &mut PerceptionResponse, request_id: u64, status: PerceptionStatus, why: &str) {
    *response = PerceptionResponse::refusal(request_id, status, why);
}

/// One query: its frame found, carried with it, the answer written into `response`.
fn relay<F: Deref<Target = Frame>>(
    request: &PerceptionRequest,
    response: &mut PerceptionResponse,
    (frames, latest, take): (
        &Subscriber<Frame>,
        &mut Option<F>,
        &mut impl FnMut(&mut Option<F>),
    ),
    link: &Link,
    counts: &mut Counts,
) {
    let started = Instant::now();
    let id = request.request_id;
    counts.queries += 1;
    if let Err((status, why)) =
        await_frame_for(request, latest, frames, take, " from the robot PC's camera")
    {
        counts.no_frame += u64::from(status == PerceptionStatus::NoFrame);
        return refuse(response, id, status, &why);
    }
    let Some(frame) = latest.as_deref() else {
        return refuse(response, id, PerceptionStatus::InternalError, "frame lost");
    };
    let payload = encode_query(request, frame, monotonic_ns(), link.coding);
    let deadline = started
        + Duration::from_millis(request.frame_wait_ms as u64)
        + PLANNER_MARGIN.saturating_sub(ANSWER_BEFORE);
    match ask(link, &payload, deadline, counts) {
        Ok(mut answer) => {
            // The capture time in this PC's clock, as the planner reads it.
            if answer.frame_seq == frame.seq {
                answer.frame_capture_ns = frame.capture_time_ns;
            }
            counts.answered += 1;
            *response = answer;
        }
        Err(why) => {
            counts.unreachable += 1;
            let why = format!(
                "the perception PC ({}) did not answer query {id} within {} ms: {why}",
                link.address,
                started.elapsed().as_millis()
            );
            tracing::warn!("{why}");
            refuse(response, id, PerceptionStatus::Unreachable, &why);
        }
    }
}

/// Sends the query until an answer comes or the deadline passes; Err: why none came.
fn ask(
    link: &Link,
    payload: &[u8],
    deadline: Instant,
    counts: &mut Counts,
) -> Result<PerceptionResponse, String> {
    let mut why = String::from("no time left to ask");
    let mut sends = 0u64;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(why);
        }
        sends += 1;
        if sends > 1 {
            counts.resent += 1;
        }
        counts.bytes_offered += payload.len() as u64;
        let replies = link
            .session
            .get(&link.key)
            .payload(payload.to_vec())
            .target(zenoh::query::QueryTarget::All)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(left)
            .wait()
            .map_err(|e| e.to_string())?;
        // The first reply settles it; the channel closes when the query ends without one.
        match replies.recv() {
            Ok(reply) => match reply.into_result() {
                Ok(sample) => {
                    return decode_answer(&sample.payload().to_bytes())
                        .map_err(|e| format!("its answer does not decode: {e}"));
                }
                // Zenoh's own error reply (its query timeout: "Timeout"), or the perception
                // gateway's refusal with its reason.
                Err(e) => {
                    why = format!(
                        "an error reply: {}",
                        e.payload().try_to_string().unwrap_or_default()
                    )
                }
            },
            Err(_) => {
                why = if sends == 1 {
                    "no reply (the link down, or its gateway not up)".into()
                } else {
                    format!("no reply to {sends} sends (the link down, or its gateway not up)")
                };
            }
        }
        std::thread::sleep(RETRY_AFTER.min(deadline.saturating_duration_since(Instant::now())));
    }
}
