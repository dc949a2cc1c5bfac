//! The IPC layer inside one process: in-place publishing, event wake-ups, deadlines, refusal
//! of a failed write. (Across processes, with SIGKILL: camera_proc/tests/publisher_restart.rs.)

use std::time::{Duration, Instant};

use shared::config::StackConfig;
use shared::ipc::{Flow, IpcNode, StreamSettings, Wake};
use shared::messages::{ArmCommand, Frame, FrameOrigin, PrimitiveKind};

fn settings(test: &str) -> StreamSettings {
    let mut ipc = StackConfig::defaults().unwrap().ipc;
    // A fixed namespace per test: a rerun reuses (and cleans) it instead of leaving new files.
    ipc.namespace = format!("t_{test}");
    StreamSettings::from_config(&ipc)
}

#[test]
fn in_place_frame_arrives_with_its_event() {
    let node = IpcNode::new("ipc_test_frames", settings("frames")).unwrap();
    let mut publisher = node.publisher::<Frame>("test/frames").unwrap();
    let subscriber = node.subscriber::<Frame>("test/frames").unwrap();
    publisher
        .publish_in_place(|f| {
            f.set_header(41, 1234, FrameOrigin::Pattern);
            f.pixels[..3].copy_from_slice(&[9, 8, 7]);
        })
        .unwrap();
    let events = subscriber.wait_events(Duration::from_secs(1)).unwrap();
    assert!(events.data);
    let sample = subscriber.receive().unwrap().expect("a frame");
    assert_eq!(sample.seq, 41);
    assert_eq!(sample.rgb(0, 0), Some([9, 8, 7]));
    assert!(sample.validate_layout().is_ok());
    assert!(subscriber.receive().unwrap().is_none());
}

#[test]
fn a_failed_write_sends_nothing() {
    let node = IpcNode::new("ipc_test_fail", settings("fail")).unwrap();
    let mut publisher = node.publisher::<ArmCommand>("test/cmd").unwrap();
    let subscriber = node.subscriber::<ArmCommand>("test/cmd").unwrap();
    let outcome = publisher
        .try_publish_in_place(|c| {
            c.command_id = 1;
            Err::<(), _>("source failed")
        })
        .unwrap();
    assert_eq!(outcome, Err("source failed"));
    assert!(subscriber.receive().unwrap().is_none());
    assert_eq!(publisher.sent(), 0);
    publisher
        .publish_copy(ArmCommand {
            command_id: 2,
            primitive: PrimitiveKind::Hold.code(),
            ..Default::default()
        })
        .unwrap();
    assert_eq!(subscriber.receive().unwrap().unwrap().command_id, 2);
}

#[test]
fn reactor_reports_data_deadline_misses_and_ticks() {
    let node = IpcNode::new("ipc_test_reactor", settings("reactor")).unwrap();
    let mut publisher = node.publisher::<ArmCommand>("test/reactor").unwrap();
    let subscriber = node.subscriber::<ArmCommand>("test/reactor").unwrap();
    let watches = [subscriber.watch(Some(Duration::from_millis(30)))];
    let (mut ready, mut missed, mut ticks) = (0, 0, 0);
    let start = Instant::now();
    publisher.publish_copy(ArmCommand::default()).unwrap();
    node.run_reactor(&watches, Some(Duration::from_millis(100)), |wake| {
        match wake {
            Wake::Ready { events, .. } => {
                assert!(events.data);
                while subscriber.receive().unwrap().is_some() {
                    ready += 1;
                }
            }
            Wake::DeadlineMissed { index } => {
                assert_eq!(index, 0);
                missed += 1;
            }
            Wake::Tick => ticks += 1,
        }
        if ticks >= 3 || start.elapsed() > Duration::from_secs(10) {
            Flow::Stop
        } else {
            Flow::Continue
        }
    })
    .unwrap();
    assert_eq!(ready, 1, "the one command sent");
    // 300 ms of silence against a 30 ms deadline: several misses, not one per poll.
    assert!((3..=12).contains(&missed), "missed {missed}");
    assert_eq!(ticks, 3);
}

#[test]
fn queries_are_answered_in_place_and_a_silent_server_times_out() {
    use shared::messages::{PerceptionRequest, PerceptionResponse, PerceptionStatus};

    let settings = settings("query");
    let client_node = IpcNode::new("ipc_test_client", settings.clone()).unwrap();
    let client = client_node
        .query_client::<PerceptionRequest, PerceptionResponse>("test/query")
        .unwrap();
    // Nobody answers yet: the pending query times out, nothing is invented.
    let pending = client
        .send(PerceptionRequest {
            request_id: 1,
            ..Default::default()
        })
        .unwrap();
    assert_eq!(
        client
            .await_response(&pending, Duration::from_millis(50))
            .unwrap(),
        None
    );
    drop(pending);

    let server_thread = std::thread::spawn(move || {
        let node = IpcNode::new("ipc_test_server", settings).unwrap();
        let server = node
            .query_server::<PerceptionRequest, PerceptionResponse>("test/query")
            .unwrap();
        let mut answered = 0;
        let watches = [server.watch(None)];
        node.run_reactor(&watches, Some(Duration::from_secs(10)), |wake| {
            if let Wake::Ready { .. } = wake {
                answered += server
                    .answer_pending(|req, resp| {
                        *resp = PerceptionResponse::default();
                        resp.request_id = req.request_id;
                        resp.status = PerceptionStatus::Ok.code();
                        resp.frame_seq = req.request_id * 10;
                    })
                    .unwrap();
            }
            if answered >= 3 || wake == Wake::Tick {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })
        .unwrap();
        answered
    });
    std::thread::sleep(Duration::from_millis(100));
    for id in 2..5u64 {
        let pending = client
            .send(PerceptionRequest {
                request_id: id,
                ..Default::default()
            })
            .unwrap();
        let response = client
            .await_response(&pending, Duration::from_secs(5))
            .unwrap()
            .expect("an answer");
        assert_eq!(response.request_id, id);
        assert_eq!(response.frame_seq, id * 10);
    }
    // The first (timed-out) request was dropped by the client, so only the three live ones count.
    assert!(server_thread.join().unwrap() >= 3);
}
