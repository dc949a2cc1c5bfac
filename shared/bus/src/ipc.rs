//! The iceoryx2 layer every process uses, so none repeats the boilerplate:
//! - [`IpcNode::new`] creates the process's node (cleaning up the resources of dead nodes, so a
//!   restarted process rejoins without anyone touching /dev/shm);
//! - every data stream is a publish-subscribe service plus an event service, opened through one
//!   function with identical settings on every side;
//! - [`Publisher::publish_in_place`] loans a sample, lets the producer write straight into it,
//!   sends it and wakes the subscribers through the event;
//! - [`IpcNode::run_reactor`] sleeps on a WaitSet (no busy polling) until data arrives, a stream
//!   misses its deadline, a tick is due or a termination signal comes; a missed deadline triggers
//!   dead-node cleanup, which in turn delivers a "publisher died" event to the stream's listeners.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::waitset::WaitSetRunResult;

use crate::services;

type Svc = ipc::Service;

/// Event ids carried by the event service of every stream.
pub mod event_ids {
    /// A sample was sent.
    pub const DATA: usize = 0;
    /// A publisher (its notifier) joined the stream.
    pub const PUBLISHER_JOINED: usize = 1;
    /// A publisher left the stream in an orderly way.
    pub const PUBLISHER_LEFT: usize = 2;
    /// A publisher's process died; reported once its node is cleaned up.
    pub const PUBLISHER_DIED: usize = 3;
    pub const MAX: usize = 7;
}

#[derive(Debug, thiserror::Error)]
#[error("ipc: {what} `{service}`: {detail}")]
pub struct IpcError {
    pub what: &'static str,
    pub service: String,
    pub detail: String,
}

fn err(what: &'static str, service: &str, detail: impl Debug) -> IpcError {
    IpcError {
        what,
        service: service.to_string(),
        detail: format!("{detail:?}"),
    }
}

/// Message types that may be written in place into a loaned sample.
///
/// # Safety
/// Every bit pattern must be a valid value of the type: integers, floats and arrays or
/// `#[repr(C)]` structs of them; no `bool`, no enum, no reference. That is why the messages carry
/// their enumerations as `u32` codes. Shared memory is always initialised bytes (zero-filled by
/// the kernel when the segment is created, later holding older samples), so a loaned slot of
/// such a type can be handed out as `&mut T` and overwritten field by field, without first
/// writing the whole (up to megabytes) value.
pub unsafe trait PlainData: ZeroCopySend + Debug + 'static {}

/// The bytes of a message, as iceoryx2 hands them between processes: for a gateway that
/// carries the message beyond this host.
pub fn plain_bytes<T: PlainData>(value: &T) -> &[u8] {
    // SAFETY: T is PlainData: plain integers, floats and arrays of them in a #[repr(C)]
    // layout, which iceoryx2 moves between processes as these very bytes.
    unsafe { std::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) }
}

/// A message from its bytes (as [`plain_bytes`] gave them); None when the length is not the
/// message's. Every bit pattern is a value of a PlainData type; what the values mean is for the
/// reader to check, as for a message read off the bus.
pub fn plain_from_bytes<T: PlainData + Default>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != size_of::<T>() {
        return None;
    }
    let mut value = T::default();
    // SAFETY: as above; the lengths are equal, and the destination is a whole T.
    unsafe {
        std::ptr::copy_nonoverlapping(
            bytes.as_ptr(),
            (&mut value as *mut T).cast::<u8>(),
            size_of::<T>(),
        );
    }
    Some(value)
}

/// The longest a query may make its server wait for its frame, whatever it asks.
pub const MAX_FRAME_WAIT: Duration = Duration::from_secs(5);

/// Waits until `latest` holds a frame the query's selector admits, up to its frame wait
/// ([`MAX_FRAME_WAIT`] at most), sleeping on the frame stream's event and taking what arrives
/// with `take` (which keeps the newest valid frame in `latest`): how a query about "the newest
/// frame after ..." finds its frame, in perception_proc and in the robot PC's gateway alike.
/// Err: the status and reason to refuse the query with (a selector of no known kind; no such
/// frame in time, `from` saying whose camera).
pub fn await_frame_for<F: std::ops::Deref<Target = crate::messages::Frame>>(
    request: &crate::messages::PerceptionRequest,
    latest: &mut Option<F>,
    frames: &Subscriber<crate::messages::Frame>,
    take: &mut impl FnMut(&mut Option<F>),
    from: &str,
) -> Result<(), (crate::messages::PerceptionStatus, String)> {
    use crate::messages::PerceptionStatus;
    let wait = Duration::from_millis(request.frame_wait_ms as u64).min(MAX_FRAME_WAIT);
    let end = std::time::Instant::now() + wait;
    loop {
        let fits = match latest.as_deref() {
            Some(frame) => request.frame.admits(frame),
            None => Ok(false),
        };
        match fits {
            Err(why) => {
                return Err((PerceptionStatus::BadRequest, why));
            }
            Ok(true) => return Ok(()),
            Ok(false) => {}
        }
        let left = end.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            let why = format!(
                "no frame matching the selector (kind {}, value {}){from} within {} ms",
                request.frame.kind,
                request.frame.value,
                wait.as_millis()
            );
            return Err((PerceptionStatus::NoFrame, why));
        }
        // Sleeps on the frame stream's event; an error here means the stream is gone.
        if frames.wait_events(left).is_err() {
            std::thread::sleep(left.min(Duration::from_millis(5)));
        }
        take(latest);
    }
}

/// The `[ipc]` section of the stack's configuration (validated there).
#[derive(Debug, Clone, PartialEq)]
pub struct IpcConfig {
    /// Prefix of every iceoryx2 resource: separate stacks (or test runs) on one machine.
    pub namespace: String,
    pub subscriber_buffer: usize,
    pub max_subscribers: usize,
    pub frame_deadline_ms: f64,
    pub arm_state_deadline_ms: f64,
    pub max_frame_age_ms: f64,
}

/// Settings every side of a stream opens it with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamSettings {
    /// iceoryx2 resource prefix (see `ipc.namespace`).
    pub namespace: String,
    pub max_subscribers: usize,
    pub max_publishers: usize,
    pub subscriber_buffer: usize,
    /// Samples a publisher may hold loaned at once.
    pub max_loaned: usize,
}

impl StreamSettings {
    pub fn from_config(ipc: &IpcConfig) -> Self {
        Self {
            namespace: ipc.namespace.clone(),
            max_subscribers: ipc.max_subscribers,
            // One live publisher per stream, plus room for a restarted one whose predecessor
            // is not yet cleaned up.
            max_publishers: 2,
            subscriber_buffer: ipc.subscriber_buffer,
            max_loaned: 2,
        }
    }
}

/// iceoryx2's configuration for the resources of `namespace`.
fn namespace_config(namespace: &str) -> Result<Config, IpcError> {
    let mut config = Config::global_config().clone();
    config.global.prefix = FileName::new(format!("{namespace}_").as_bytes())
        .map_err(|e| err("namespace", namespace, e))?;
    Ok(config)
}

/// Why a namespace's files were kept.
#[derive(Debug, thiserror::Error)]
pub enum NamespaceCleanupError {
    #[error("namespace {namespace}: {alive} node(s) still alive; nothing removed")]
    InUse { namespace: String, alive: usize },
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// Removes what `namespace` leaves on the machine once none of its processes is alive: the
/// resources of its dead nodes (processes that were killed) and iceoryx2's node-counter segment
/// (`/dev/shm/<namespace>_…global_mgmt`), which iceoryx2 keeps by design. For the namespaces of
/// tests (see [`NamespaceCleanup`]); the stack's own namespace keeps its segment between runs.
pub fn remove_namespace(namespace: &str) -> Result<(), NamespaceCleanupError> {
    let config = namespace_config(namespace)?;
    let mut alive = 0;
    let mut dead = Vec::new();
    Node::<Svc>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(view) => dead.push(view),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => alive += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err("list nodes", namespace, e))?;
    if alive > 0 {
        return Err(NamespaceCleanupError::InUse {
            namespace: namespace.to_string(),
            alive,
        });
    }
    for view in dead {
        view.blocking_remove_stale_resources(Duration::from_secs(1))
            .map_err(|e| err("remove a dead node", namespace, e))?;
    }
    // SAFETY: no process of the namespace is alive (checked above), which is the condition
    // iceoryx2 states for removing the segment.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Svc>(&config) }
        .map_err(|e| err("remove the node-counter segment", namespace, e))?;
    Ok(())
}

/// Removes a test namespace's files when dropped ([`remove_namespace`]). Declare it first in a
/// test, so it is dropped after every node and child process of the namespace; a namespace
/// still in use is reported on stderr and kept.
pub struct NamespaceCleanup(pub String);

impl Drop for NamespaceCleanup {
    fn drop(&mut self) {
        if let Err(e) = remove_namespace(&self.0) {
            eprintln!("leaving iceoryx2 files behind: {e}");
        }
    }
}

/// A process's node: the handle through which it opens every stream.
pub struct IpcNode {
    node: Node<Svc>,
    settings: StreamSettings,
    /// Dead nodes whose resources this node removed when it was created.
    pub cleaned_at_start: u64,
}

impl IpcNode {
    pub fn new(name: &str, settings: StreamSettings) -> Result<Self, IpcError> {
        // iceoryx2 logs at Info by default ("No config file was loaded"); keep the processes'
        // output for what matters, unless IOX2_LOG_LEVEL says otherwise.
        set_log_level_from_env_or(LogLevel::Error);
        let node_name: NodeName = name.try_into().map_err(|e| err("node name", name, e))?;
        let config = namespace_config(&settings.namespace)?;
        let node = NodeBuilder::new()
            .config(&config)
            .name(&node_name)
            .create::<Svc>()
            .map_err(|e| err("create node", name, e))?;
        // Node creation already removes dead nodes; count what is left to report it.
        let cleaned_at_start = node.try_cleanup_dead_nodes().cleanups;
        // iceoryx2 installs its signal handler on the first wait: install it now, then give
        // the watchdog's SIGABRT back its default, so that it ends a hung process, and SIGCONT
        // its own, so that the one sent after a SIGTERM does not take the SIGTERM's place.
        let _ = node.wait(Duration::ZERO);
        platform::shutdown::let_abort_end_the_process();
        platform::shutdown::keep_continue_from_hiding_a_termination();
        Ok(Self {
            node,
            settings,
            cleaned_at_start,
        })
    }

    pub fn name(&self) -> String {
        self.node.name().to_string()
    }

    /// The underlying iceoryx2 node, for services this layer does not wrap.
    pub fn raw(&self) -> &Node<Svc> {
        &self.node
    }

    /// True once SIGINT or SIGTERM arrived (iceoryx2 handles both for the node).
    pub fn termination_requested(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }

    /// Removes the resources of dead nodes now; returns how many were cleaned. Their notifiers
    /// being removed makes every listener of their streams receive [`event_ids::PUBLISHER_DIED`].
    pub fn reap_dead_nodes(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }

    /// Names of nodes whose process died without cleaning up (seen through the node list).
    pub fn dead_node_names(&self) -> Result<Vec<String>, IpcError> {
        let mut dead = vec![];
        Node::<Svc>::list(self.node.config(), |state| {
            if let NodeState::Dead(view) = state {
                let name = view
                    .details()
                    .as_ref()
                    .map(|d| d.name().to_string())
                    .unwrap_or_else(|| "(unnamed)".to_string());
                dead.push(name);
            }
            CallbackProgression::Continue
        })
        .map_err(|e| err("list nodes", "(all)", e))?;
        Ok(dead)
    }

    /// True when a node of that name belongs to a living process.
    pub fn node_alive(&self, name: &str) -> Result<bool, IpcError> {
        let mut alive = false;
        Node::<Svc>::list(self.node.config(), |state| {
            if let NodeState::Alive(view) = state
                && view
                    .details()
                    .as_ref()
                    .is_some_and(|d| d.name().as_str() == name)
            {
                alive = true;
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        })
        .map_err(|e| err("list nodes", name, e))?;
        Ok(alive)
    }

    fn open_event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        let service_name = ServiceName::new(name).map_err(|e| err("service name", name, e))?;
        self.node
            .service_builder(&service_name)
            .event()
            .max_notifiers(self.settings.max_publishers)
            .max_listeners(self.settings.max_subscribers)
            .event_id_max_value(event_ids::MAX)
            .notifier_created_event(EventId::new(event_ids::PUBLISHER_JOINED))
            .notifier_dropped_event(EventId::new(event_ids::PUBLISHER_LEFT))
            .notifier_dead_event(EventId::new(event_ids::PUBLISHER_DIED))
            .open_or_create()
            .map_err(|e| err("open event service", name, e))
    }

    fn open_stream<T: PlainData>(
        &self,
        stream: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, IpcError>
    {
        let service_name = ServiceName::new(stream).map_err(|e| err("service name", stream, e))?;
        self.node
            .service_builder(&service_name)
            .publish_subscribe::<T>()
            .max_publishers(self.settings.max_publishers)
            .max_subscribers(self.settings.max_subscribers)
            .subscriber_max_buffer_size(self.settings.subscriber_buffer)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| err("open stream", stream, e))
    }

    pub fn publisher<T: PlainData>(&self, stream: &str) -> Result<Publisher<T>, IpcError> {
        let service = self.open_stream::<T>(stream)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(self.settings.max_loaned)
            .create()
            .map_err(|e| err("create publisher", stream, e))?;
        let notifier = self
            .open_event(&services::event_name(stream))?
            .notifier_builder()
            .default_event_id(EventId::new(event_ids::DATA))
            .create()
            .map_err(|e| err("create notifier", stream, e))?;
        Ok(Publisher {
            stream: stream.to_string(),
            publisher,
            notifier,
            sent: 0,
        })
    }

    pub fn subscriber<T: PlainData>(&self, stream: &str) -> Result<Subscriber<T>, IpcError> {
        let service = self.open_stream::<T>(stream)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(self.settings.subscriber_buffer)
            .create()
            .map_err(|e| err("create subscriber", stream, e))?;
        let listener = self
            .open_event(&services::event_name(stream))?
            .listener_builder()
            .create()
            .map_err(|e| err("create listener", stream, e))?;
        Ok(Subscriber {
            stream: stream.to_string(),
            subscriber,
            listener,
        })
    }

    fn open_query_service<Req: PlainData + Default, Resp: PlainData + Default>(
        &self,
        name: &str,
    ) -> Result<
        iceoryx2::service::port_factory::request_response::PortFactory<Svc, Req, (), Resp, ()>,
        IpcError,
    > {
        let service_name = ServiceName::new(name).map_err(|e| err("service name", name, e))?;
        self.node
            .service_builder(&service_name)
            .request_response::<Req, Resp>()
            .max_clients(self.settings.max_publishers)
            .max_servers(self.settings.max_publishers)
            .max_active_requests_per_client(self.settings.subscriber_buffer)
            .max_response_buffer_size(self.settings.subscriber_buffer)
            .max_loaned_requests(self.settings.max_loaned)
            .open_or_create()
            .map_err(|e| err("open query service", name, e))
    }

    /// The asking side of a request/response service (the planner's perception queries).
    pub fn query_client<Req: PlainData + Default, Resp: PlainData + Default>(
        &self,
        name: &str,
    ) -> Result<QueryClient<Req, Resp>, IpcError> {
        let client = self
            .open_query_service::<Req, Resp>(name)?
            .client_builder()
            .create()
            .map_err(|e| err("create client", name, e))?;
        let request_notifier = self
            .open_event(&query_event_name(name, "request"))?
            .notifier_builder()
            .default_event_id(EventId::new(event_ids::DATA))
            .create()
            .map_err(|e| err("create notifier", name, e))?;
        let response_listener = self
            .open_event(&query_event_name(name, "response"))?
            .listener_builder()
            .create()
            .map_err(|e| err("create listener", name, e))?;
        Ok(QueryClient {
            name: name.to_string(),
            client,
            request_notifier,
            response_listener,
        })
    }

    /// The answering side of a request/response service.
    pub fn query_server<Req: PlainData + Default, Resp: PlainData + Default>(
        &self,
        name: &str,
    ) -> Result<QueryServer<Req, Resp>, IpcError> {
        let server = self
            .open_query_service::<Req, Resp>(name)?
            .server_builder()
            .create()
            .map_err(|e| err("create server", name, e))?;
        let request_listener = self
            .open_event(&query_event_name(name, "request"))?
            .listener_builder()
            .create()
            .map_err(|e| err("create listener", name, e))?;
        let response_notifier = self
            .open_event(&query_event_name(name, "response"))?
            .notifier_builder()
            .default_event_id(EventId::new(event_ids::DATA))
            .create()
            .map_err(|e| err("create notifier", name, e))?;
        Ok(QueryServer {
            name: name.to_string(),
            server,
            request_listener,
            response_notifier,
        })
    }

    /// Sleeps until something happens on `watches` (or the tick), then calls `on_wake`; returns
    /// when `on_wake` says [`Flow::Stop`] or SIGINT/SIGTERM arrives. A deadline miss first reaps
    /// dead nodes, so the death of a silent publisher shows up as an event.
    pub fn run_reactor(
        &self,
        watches: &[Watch<'_>],
        tick: Option<Duration>,
        mut on_wake: impl FnMut(Wake) -> Flow,
    ) -> Result<Exit, IpcError> {
        let waitset = WaitSetBuilder::new()
            .create::<Svc>()
            .map_err(|e| err("create waitset", "(reactor)", e))?;
        let mut guards = Vec::with_capacity(watches.len());
        for w in watches {
            let guard = match w.deadline {
                Some(d) => waitset.attach_deadline(w.listener, d),
                None => waitset.attach_notification(w.listener),
            }
            .map_err(|e| err("attach to waitset", w.stream, e))?;
            guards.push(guard);
        }
        let tick_guard = tick
            .map(|t| waitset.attach_interval(t))
            .transpose()
            .map_err(|e| err("attach interval", "(reactor)", e))?;

        loop {
            let mut stop = false;
            let mut failure = None;
            let result = waitset.wait_and_process_once(|id| {
                for (index, (guard, watch)) in guards.iter().zip(watches).enumerate() {
                    let wake = if id.has_event_from(guard) {
                        match drain_events(watch.listener) {
                            Ok(events) => Wake::Ready { index, events },
                            Err(e) => {
                                failure = Some(err("read events", watch.stream, e));
                                return CallbackProgression::Stop;
                            }
                        }
                    } else if id.has_missed_deadline(guard) {
                        self.reap_dead_nodes();
                        Wake::DeadlineMissed { index }
                    } else {
                        continue;
                    };
                    if on_wake(wake) == Flow::Stop {
                        stop = true;
                        return CallbackProgression::Stop;
                    }
                }
                if let Some(g) = &tick_guard
                    && id.has_event_from(g)
                    && on_wake(Wake::Tick) == Flow::Stop
                {
                    stop = true;
                    return CallbackProgression::Stop;
                }
                CallbackProgression::Continue
            });
            if let Some(e) = failure {
                return Err(e);
            }
            match result.map_err(|e| err("wait", "(reactor)", e))? {
                _ if stop => return Ok(Exit::Stopped),
                WaitSetRunResult::TerminationRequest => return Ok(Exit::Signal),
                // Any other signal cut the wait short (SIGCONT after a SIGSTOP, SIGCHLD, ...):
                // not a request to end, so wait again. SIGINT and SIGTERM come back as
                // termination requests.
                WaitSetRunResult::Interrupt if !self.termination_requested() => {}
                WaitSetRunResult::Interrupt => return Ok(Exit::Signal),
                _ => {}
            }
        }
    }
}

fn drain_events(
    listener: &Listener<Svc>,
) -> Result<StreamEvents, iceoryx2::port::listener::ListenerWaitError> {
    let mut events = StreamEvents::default();
    listener.try_wait(|activation| events.record(activation.id.as_value()))?;
    Ok(events)
}

/// What the event service of a stream reported since the last wake-up.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamEvents {
    pub data: bool,
    pub publisher_joined: bool,
    pub publisher_left: bool,
    pub publisher_died: bool,
}

impl StreamEvents {
    fn record(&mut self, event_id: usize) {
        match event_id {
            event_ids::DATA => self.data = true,
            event_ids::PUBLISHER_JOINED => self.publisher_joined = true,
            event_ids::PUBLISHER_LEFT => self.publisher_left = true,
            event_ids::PUBLISHER_DIED => self.publisher_died = true,
            _ => {}
        }
    }
}

/// One stream attached to the reactor, with the deadline it is expected to keep.
pub struct Watch<'a> {
    stream: &'a str,
    listener: &'a Listener<Svc>,
    deadline: Option<Duration>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// The event service of `watches[index]` fired.
    Ready { index: usize, events: StreamEvents },
    /// `watches[index]` was silent for its whole deadline.
    DeadlineMissed { index: usize },
    /// The reactor's tick.
    Tick,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// `on_wake` returned [`Flow::Stop`].
    Stopped,
    /// SIGINT or SIGTERM.
    Signal,
}

pub struct Publisher<T: PlainData> {
    stream: String,
    publisher: iceoryx2::port::publisher::Publisher<Svc, T, ()>,
    notifier: Notifier<Svc>,
    sent: u64,
}

impl<T: PlainData> Publisher<T> {
    /// Loans a sample, lets `write` fill it where it lies, sends it and wakes the subscribers.
    /// `write` sees the slot's previous bytes: it must set every field that matters.
    pub fn publish_in_place(&mut self, write: impl FnOnce(&mut T)) -> Result<(), IpcError> {
        self.send_in_place(write)?;
        self.wake()
    }

    /// As [`Self::publish_in_place`] without the event: for consumers that poll.
    pub fn send_in_place(&mut self, write: impl FnOnce(&mut T)) -> Result<(), IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err("loan", &self.stream, e))?;
        // SAFETY: T is PlainData: every bit pattern is a valid T and shared memory always holds
        // initialised bytes, so the slot is a valid (if stale) T that `write` overwrites.
        let slot = unsafe { &mut *sample.payload_mut().as_mut_ptr() };
        write(slot);
        // SAFETY: as above, the slot holds a valid T.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| err("send", &self.stream, e))?;
        self.sent += 1;
        Ok(())
    }

    /// As [`Self::publish_in_place`] for a producer that can fail: the sample is sent (and the
    /// subscribers woken) only when `write` returns Ok; on Err the loan goes back unsent.
    pub fn try_publish_in_place<R, E>(
        &mut self,
        write: impl FnOnce(&mut T) -> Result<R, E>,
    ) -> Result<Result<R, E>, IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err("loan", &self.stream, e))?;
        // SAFETY: see send_in_place.
        let slot = unsafe { &mut *sample.payload_mut().as_mut_ptr() };
        let outcome = write(slot);
        if outcome.is_ok() {
            // SAFETY: see send_in_place.
            let sample = unsafe { sample.assume_init() };
            sample.send().map_err(|e| err("send", &self.stream, e))?;
            self.sent += 1;
            self.wake()?;
        }
        Ok(outcome)
    }

    /// Sends a copy of a small value and wakes the subscribers.
    pub fn publish_copy(&mut self, value: T) -> Result<(), IpcError> {
        self.publish_in_place(|slot| *slot = value)
    }

    /// Wakes the subscribers (after [`Self::send_in_place`]).
    pub fn wake(&self) -> Result<(), IpcError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| err("notify", &self.stream, e))
    }

    pub fn sent(&self) -> u64 {
        self.sent
    }
}

pub struct Subscriber<T: PlainData> {
    stream: String,
    subscriber: iceoryx2::port::subscriber::Subscriber<Svc, T, ()>,
    listener: Listener<Svc>,
}

impl<T: PlainData> Subscriber<T> {
    /// The next sample, oldest first.
    pub fn receive(&self) -> Result<Option<Sample<Svc, T, ()>>, IpcError> {
        self.subscriber
            .receive()
            .map_err(|e| err("receive", &self.stream, e))
    }

    /// Drains the buffer and keeps only the newest sample: what a consumer of frames wants.
    pub fn receive_latest(&self) -> Result<Option<Sample<Svc, T, ()>>, IpcError> {
        let mut latest = None;
        while let Some(s) = self.receive()? {
            latest = Some(s);
        }
        Ok(latest)
    }

    /// This stream as a reactor attachment, expected to deliver at least once per `deadline`.
    pub fn watch(&self, deadline: Option<Duration>) -> Watch<'_> {
        Watch {
            stream: &self.stream,
            listener: &self.listener,
            deadline,
        }
    }

    /// Collects the stream's pending events without sleeping (for callers outside a reactor).
    pub fn take_events(&self) -> Result<StreamEvents, IpcError> {
        drain_events(&self.listener).map_err(|e| err("read events", &self.stream, e))
    }

    /// Sleeps at most `timeout` for the stream's next event (one stream, no reactor).
    pub fn wait_events(&self, timeout: Duration) -> Result<StreamEvents, IpcError> {
        let mut events = StreamEvents::default();
        self.listener
            .timed_wait(|a| events.record(a.id.as_value()), timeout)
            .map_err(|e| err("wait", &self.stream, e))?;
        Ok(events)
    }
}

fn query_event_name(service: &str, side: &str) -> String {
    format!("{service}/{side}_event")
}

/// A query sent and not yet answered.
pub type PendingQuery<Req, Resp> =
    iceoryx2::pending_response::PendingResponse<Svc, Req, (), Resp, ()>;

pub struct QueryClient<Req: PlainData + Default, Resp: PlainData + Default> {
    name: String,
    client: iceoryx2::port::client::Client<Svc, Req, (), Resp, ()>,
    request_notifier: Notifier<Svc>,
    response_listener: Listener<Svc>,
}

impl<Req: PlainData + Default, Resp: PlainData + Default + Copy> QueryClient<Req, Resp> {
    /// Sends a request and wakes the server.
    pub fn send(&self, request: Req) -> Result<PendingQuery<Req, Resp>, IpcError> {
        let pending = self
            .client
            .send_copy(request)
            .map_err(|e| err("send request", &self.name, e))?;
        self.request_notifier
            .notify()
            .map_err(|e| err("notify", &self.name, e))?;
        Ok(pending)
    }

    /// The answer to `pending`, sleeping on the response event; None after `timeout` (a dead or
    /// busy server: the caller decides what to do, nothing is assumed).
    pub fn await_response(
        &self,
        pending: &PendingQuery<Req, Resp>,
        timeout: Duration,
    ) -> Result<Option<Resp>, IpcError> {
        let end = std::time::Instant::now() + timeout;
        loop {
            if let Some(response) = pending
                .receive()
                .map_err(|e| err("receive response", &self.name, e))?
            {
                return Ok(Some(*response));
            }
            let left = end.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.response_listener
                .timed_wait(|_| {}, left)
                .map_err(|e| err("wait", &self.name, e))?;
        }
    }
}

pub struct QueryServer<Req: PlainData + Default, Resp: PlainData + Default> {
    name: String,
    server: iceoryx2::port::server::Server<Svc, Req, (), Resp, ()>,
    request_listener: Listener<Svc>,
    response_notifier: Notifier<Svc>,
}

impl<Req: PlainData + Default, Resp: PlainData + Default> QueryServer<Req, Resp> {
    /// The request stream as a reactor attachment.
    pub fn watch(&self, deadline: Option<Duration>) -> Watch<'_> {
        Watch {
            stream: &self.name,
            listener: &self.request_listener,
            deadline,
        }
    }

    /// Answers every pending request: `answer` writes the response in place into the loaned
    /// response sample. Returns how many were answered.
    pub fn answer_pending(
        &self,
        mut answer: impl FnMut(&Req, &mut Resp),
    ) -> Result<usize, IpcError> {
        let mut answered = 0;
        while let Some(active) = self
            .server
            .receive()
            .map_err(|e| err("receive request", &self.name, e))?
        {
            let mut response = active
                .loan_uninit()
                .map_err(|e| err("loan response", &self.name, e))?;
            // SAFETY: Resp is PlainData (see Publisher::send_in_place).
            let slot = unsafe { &mut *response.payload_mut().as_mut_ptr() };
            answer(&active, slot);
            // SAFETY: as above.
            let response = unsafe { response.assume_init() };
            response
                .send()
                .map_err(|e| err("send response", &self.name, e))?;
            answered += 1;
        }
        if answered > 0 {
            self.response_notifier
                .notify()
                .map_err(|e| err("notify", &self.name, e))?;
        }
        Ok(answered)
    }
}

// SAFETY (all below): integers, floats, arrays and #[repr(C)] structs of them only; enumerations
// travel as u32 codes (see crate::messages).
unsafe impl PlainData for crate::messages::Frame {}
unsafe impl PlainData for crate::messages::ArmCommand {}
unsafe impl PlainData for crate::messages::ArmState {}
unsafe impl PlainData for crate::messages::CableState {}
unsafe impl PlainData for crate::messages::PerceptionRequest {}
unsafe impl PlainData for crate::messages::PerceptionResponse {}
unsafe impl PlainData for crate::messages::PerceptionAnswer {}
