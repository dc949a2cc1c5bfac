//! The perception PC's gateway: the robot PC's queries taken off Zenoh, each one's frame
//! published on this PC's frame stream (in place, as a camera would) and the query put to
//! perception_proc about exactly that frame; the answer sent back and kept, so that a query
//! sent again is answered from what was kept and perception never runs one query twice.

use std::collections::HashSet;
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, Publisher, QueryClient, StreamSettings};
use bus::messages::{Frame, PerceptionRequest, PerceptionResponse, PerceptionStatus};
use bus::services;
use platform::clock::monotonic_ns;
use platform::sd_notify::{self, Watchdog};
use stack_config::StackConfig;
use zenoh::Wait;

use crate::GatewayError;
use crate::link::{self, Side};
use gateway_wire::answered::{Answered, KEPT, QueryId};
use gateway_wire::envelope::{decode_query, encode_answer};

/// How often the loop looks up from an empty queue (the watchdog, a stop request).
const POLL: Duration = Duration::from_millis(100);
const REPORT_EVERY: Duration = Duration::from_secs(5);
/// perception_proc's answer may take its models' time beyond the frame wait.
const PERCEPTION_MARGIN: Duration = Duration::from_secs(3);

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Queries taken off the link.
    pub received: u64,
    /// Put to perception_proc (each once).
    pub asked: u64,
    /// Sent again by the robot PC and answered from the kept answers.
    pub from_kept: u64,
    /// Bytes that are no query, or a frame that does not decode: refused, the reason sent back.
    pub refused: u64,
    /// perception_proc did not answer in time: the refusal sent back, nothing kept.
    pub perception_silent: u64,
    /// Queries put to perception a second time: only one perception was silent on (its
    /// answer never came, so none was kept); any other is a bug.
    pub asked_twice: u64,
}

/// Serves the robot PC's queries until SIGINT/SIGTERM.
pub fn run(config: &StackConfig) -> Result<(), GatewayError> {
    let node = IpcNode::new(
        "perception_gateway",
        StreamSettings::from_config(&config.ipc),
    )?;
    let mut frames = node.publisher::<Frame>(services::CAMERA_FRAMES)?;
    let client =
        node.query_client::<PerceptionRequest, PerceptionResponse>(services::PERCEPTION_QUERY)?;
    let session = link::open(Side::Perception, &config.hosts)?;
    let queryable = session
        .declare_queryable(link::query_key(&config.ipc.namespace))
        .wait()
        .map_err(|e| GatewayError::Link(link::LinkError::Zenoh(e.to_string())))?;
    tracing::info!(
        "answering the robot PC's perception queries on tcp/{}",
        config.hosts.perception_listen
    );
    sd_notify::ready_or_log();
    let mut watchdog = Watchdog::from_env();
    let mut answered = Answered::new(KEPT);
    let mut asked = HashSet::new();
    let mut counts = Counts::default();
    let mut reported = Instant::now();
    while !node.termination_requested() {
        watchdog.tick();
        if reported.elapsed() >= REPORT_EVERY {
            say(&counts);
            reported = Instant::now();
        }
        let query = match queryable.recv_timeout(POLL) {
            Ok(Some(q)) => q,
            Ok(None) => continue,
            Err(e) => return Err(GatewayError::Link(link::LinkError::Zenoh(e.to_string()))),
        };
        counts.received += 1;
        let reply = answer(
            &query,
            &mut frames,
            &client,
            (&mut answered, &mut asked),
            &mut counts,
        );
        let sent = match reply {
            Ok(bytes) => query.reply(query.key_expr().clone(), bytes).wait(),
            Err(why) => {
                tracing::warn!("{why}");
                query.reply_err(why).wait()
            }
        };
        if let Err(e) = sent {
            // The robot PC gave up on it (its timeout), or the link went: it asks again.
            tracing::warn!("reply not sent: {e}");
        }
    }
    tracing::info!("termination requested");
    say(&counts);
    Ok(())
}

fn say(c: &Counts) {
    tracing::info!(
        "queries {} (asked perception {}, asked twice {}, answered again from those kept {}, refused {}, perception silent {})",
        c.received,
        c.asked,
        c.asked_twice,
        c.from_kept,
        c.refused,
        c.perception_silent
    );
}

/// The answer to one query from the link, as bytes for it; Err: why it cannot be answered.
fn answer(
    query: &zenoh::query::Query,
    frames: &mut Publisher<Frame>,
    client: &QueryClient<PerceptionRequest, PerceptionResponse>,
    (answered, asked): (&mut Answered, &mut HashSet<QueryId>),
    counts: &mut Counts,
) -> Result<Vec<u8>, String> {
    let bytes = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
    let q = decode_query(&bytes).map_err(|e| {
        counts.refused += 1;
        format!("a query that is none: {e}")
    })?;
    let id = (q.request.episode_id, q.request.request_id);
    if let Some(kept) = answered.get(id) {
        counts.from_kept += 1;
        return Ok(kept.to_vec());
    }
    let now = monotonic_ns();
    let written = frames
        .try_publish_in_place(|f| q.write_frame(f, now))
        .map_err(|e| format!("frame stream: {e}"))?;
    if let Err(e) = written {
        counts.refused += 1;
        return Err(format!("query {}: its frame: {e}", q.request.request_id));
    }
    let request = q.local_request(now);
    counts.asked += 1;
    counts.asked_twice += u64::from(!asked.insert(id));
    let wait = Duration::from_millis(request.frame_wait_ms as u64) + PERCEPTION_MARGIN;
    let pending = client.send(request).map_err(|e| e.to_string())?;
    let response = match client.await_response(&pending, wait) {
        Ok(Some(r)) => r,
        Ok(None) => {
            counts.perception_silent += 1;
            // Not kept: asked again, it is put to perception again.
            return Ok(encode_answer(&PerceptionResponse::refusal(
                request.request_id,
                PerceptionStatus::Unreachable,
                &format!(
                    "perception_proc on the perception PC did not answer within {} ms (restarting?)",
                    wait.as_millis()
                ),
            )));
        }
        Err(e) => return Err(e.to_string()),
    };
    let bytes = encode_answer(&response);
    answered.keep(id, bytes.clone());
    Ok(bytes)
}
