//! The stack's process graph, declared once.
//!
//! [`PROCESSES`] describes every process: its binary and systemd unit, its readiness and
//! watchdog, the restart policy, the bus services it publishes, serves, subscribes and queries,
//! its start order and unit ordering, and the sandbox and real-time settings that differ
//! between processes. The launcher starts the stack from it, and `launcher units` writes
//! deploy/systemd from it, so the two cannot drift apart.
//!
//! The service names stay in `bus::services`, beside the message types they carry and the IPC
//! layer every process opens them through; the graph only refers to them. Moving them here
//! would make every process compile the graph to open a stream.

use std::time::Duration;

use bus::services::{
    ARM_COMMANDS, ARM_STATE, CAMERA_FRAMES, PERCEPTION_ANSWERS, PERCEPTION_QUERY, WORLD_CABLE,
};

/// Names a process of the graph (for the orderings between them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Id {
    World,
    Recorder,
    Arm,
    Camera,
    Perception,
    PerceptionGateway,
    RobotGateway,
    Planner,
}

impl Id {
    pub fn process(self) -> &'static Process {
        match self {
            Id::World => &WORLD,
            Id::Recorder => &RECORDER,
            Id::Arm => &ARM,
            Id::Camera => &CAMERA,
            Id::Perception => &PERCEPTION,
            Id::PerceptionGateway => &PERCEPTION_GATEWAY,
            Id::RobotGateway => &ROBOT_GATEWAY,
            Id::Planner => &PLANNER,
        }
    }
}

/// One process of the stack.
#[derive(Debug, PartialEq)]
pub struct Process {
    pub id: Id,
    /// The executable's name (in the launcher's `--bin-dir`, or /opt/untangle/bin), also the
    /// name `launcher --only` takes.
    pub binary: &'static str,
    /// The systemd unit that runs it.
    pub unit: &'static str,
    /// What the process is, the unit's header comment.
    pub about: &'static str,
    /// The unit's `Description=`, after "Cable untangling stack: ".
    pub description: &'static str,
    /// Simulation only: never started on the robot PC. The launcher starts it only when the
    /// camera renders the simulated world; untangle.target does not want it, its unit joins the
    /// target only where it is enabled.
    pub sim_only: bool,
    /// Started only when asked for (`record.enabled`, or `launcher --record`); untangle.target
    /// does not want it either, its unit joins the target only where it is enabled.
    pub on_demand: bool,
    /// The PC it runs on when the stack spans two (`hosts.mode = "two"`); on one PC every
    /// process but the gateways runs there.
    pub host: Host,
    /// A gateway between the two PCs: started only when the stack spans two. Its unit joins
    /// untangle.target only where it is enabled.
    pub two_hosts_only: bool,
    /// Its exit with status 0 ends the episode: the launcher then stops the stack (systemd
    /// leaves the others running). The launcher's arguments after `--` go to it.
    pub ends_episode: bool,
    pub readiness: Readiness,
    pub watchdog: Watchdog,
    pub restart: RestartPolicy,
    /// How long it may take to end after SIGTERM (or after the watchdog's SIGABRT) before
    /// SIGKILL: the units' `TimeoutStopSec=`.
    pub stop_timeout: Duration,
    pub bus: BusUse,
    pub order: Order,
    /// Arguments its unit adds after `--config`; the launcher passes its own instead.
    pub unit_args: &'static [&'static str],
    /// Run by its unit after every stop (`ExecStopPost=`).
    pub after_stop: Option<StopCommand>,
    /// `Environment=` of its unit: the robot PC's install paths. Under the launcher a process
    /// inherits the launcher's environment.
    pub unit_environment: &'static [(&'static str, &'static str)],
    /// Real-time scheduling and limits; None: `RestrictRealtime=yes`.
    pub realtime: Option<Realtime>,
    pub sandbox: Sandbox,
}

/// A PC of a stack that spans two: the robot's, which keeps the arm loop, and the one beside
/// it that runs the networks (a GPU PC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Host {
    Robot,
    Perception,
}

impl Host {
    pub fn name(self) -> &'static str {
        match self {
            Host::Robot => "robot",
            Host::Perception => "perception",
        }
    }
}

/// Where the launcher runs: the whole stack on one PC, or one PC's share of two.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    OneHost,
    TwoHosts(Host),
}

impl Process {
    /// It runs on this layout's PC.
    pub fn runs_in(&self, layout: Layout) -> bool {
        match layout {
            Layout::OneHost => !self.two_hosts_only,
            Layout::TwoHosts(host) => self.host == host,
        }
    }
}

/// A service the gateways do not carry between the hosts: perception's copies of its answers
/// for the recorder, which on the robot PC hears none when perception runs beside it.
pub const NOT_CARRIED: &[&str] = &[PERCEPTION_ANSWERS];

/// How a process tells it is ready. Every process is `Type=notify`, `NotifyAccess=main`.
#[derive(Debug, PartialEq)]
pub enum Readiness {
    /// It sends `READY=1` once `once` holds; what is ordered after it starts only then.
    Notify { once: &'static str },
}

/// The watchdog a process is given (`WatchdogSec=`, `$WATCHDOG_USEC`): silent that long, it
/// gets SIGABRT and is restarted.
#[derive(Debug, PartialEq)]
pub struct Watchdog {
    pub interval: Duration,
    /// What keeps it alive, and why the interval is what it is.
    pub fed_from: &'static str,
}

/// `Restart=on-failure`: a non-zero exit, a signal or a watchdog timeout restarts a process;
/// exit status 0 does not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestartPolicy {
    /// systemd's fixed delay before a restart (`RestartSec=`).
    pub restart_sec: Duration,
    /// The launcher's delay instead: this after the first failure in the window, doubling
    /// with each further one up to `backoff_max`.
    pub backoff_first: Duration,
    pub backoff_max: Duration,
    /// At most `start_limit_burst` starts, the first one included, in any
    /// `start_limit_interval` (`StartLimitIntervalSec=`, `StartLimitBurst=`); then systemd
    /// leaves the unit failed and the launcher stops the stack.
    pub start_limit_interval: Duration,
    pub start_limit_burst: u32,
}

/// The one restart policy of every process.
pub const RESTART: RestartPolicy = RestartPolicy {
    restart_sec: Duration::from_secs(1),
    backoff_first: Duration::from_millis(100),
    backoff_max: Duration::from_secs(8),
    start_limit_interval: Duration::from_secs(60),
    start_limit_burst: 5,
};

/// How long every process may take to stop.
pub const STOP_TIMEOUT: Duration = Duration::from_secs(5);

/// The bus services (`bus::services`) a process opens, by role. Each data stream has one
/// publisher, each query one server.
#[derive(Debug, PartialEq)]
pub struct BusUse {
    pub publishes: &'static [&'static str],
    pub subscribes: &'static [&'static str],
    /// Request/response services it answers.
    pub serves: &'static [&'static str],
    /// Request/response services it asks.
    pub queries: &'static [&'static str],
}

/// The unit's ordering. `Wants=` plus `After=`, never `Requires=`: with `Requires=`, a peer
/// that fails and is restarted would stop (and not restart) its dependents; each process
/// survives its peers' restarts by itself.
#[derive(Debug, PartialEq)]
pub struct Order {
    pub wants: &'static [Id],
    pub after: &'static [Id],
    pub before: &'static [Id],
    /// Why, for the unit's comment.
    pub why: Option<&'static str>,
}

/// A command a unit runs after the process stopped.
#[derive(Debug, PartialEq)]
pub struct StopCommand {
    /// Installed beside the processes' binaries.
    pub binary: &'static str,
    pub args: &'static [&'static str],
    pub why: &'static str,
}

/// The real-time settings of a process whose threads take a real-time policy themselves.
#[derive(Debug, PartialEq)]
pub struct Realtime {
    /// `CPUSchedulingPolicy=`, the policy the whole process starts with.
    pub policy: &'static str,
    /// `CPUSchedulingPriority=`: the process's threads, below the loop's own priority.
    pub process_priority: u32,
    /// `LimitRTPRIO=`: the highest priority a thread may take (keep it >= the loop's).
    pub limit_rtprio: u32,
    /// `LimitMEMLOCK=`: for mlockall.
    pub limit_memlock: &'static str,
    pub why: &'static str,
}

/// What the sandbox lets a process do beyond what every unit allows.
#[derive(Debug, PartialEq)]
pub struct Sandbox {
    /// `RestrictAddressFamilies=`.
    pub address_families: &'static [AddressFamily],
    pub address_families_why: &'static str,
    pub write_execute: WriteExecute,
    /// Device access (every unit has `DevicePolicy=closed`).
    pub devices: Option<Devices>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AddressFamily {
    Unix,
    Inet,
    Inet6,
    Netlink,
}

impl AddressFamily {
    pub fn name(self) -> &'static str {
        match self {
            AddressFamily::Unix => "AF_UNIX",
            AddressFamily::Inet => "AF_INET",
            AddressFamily::Inet6 => "AF_INET6",
            AddressFamily::Netlink => "AF_NETLINK",
        }
    }
}

/// Whether the process may map memory writable and executable (`MemoryDenyWriteExecute=`).
#[derive(Debug, PartialEq)]
pub enum WriteExecute {
    Denied { why: Option<&'static str> },
    Allowed { why: &'static str },
}

/// Devices a process opens.
#[derive(Debug, PartialEq)]
pub struct Devices {
    /// `SupplementaryGroups=`: the group owning the device nodes.
    pub group: &'static str,
    /// `DeviceAllow=`.
    pub allow: &'static str,
    pub why: &'static str,
}

/// untangle.target: the stack on the robot PC.
#[derive(Debug, PartialEq)]
pub struct Target {
    pub unit: &'static str,
    pub about: &'static str,
    pub description: &'static str,
}

pub static TARGET: Target = Target {
    unit: "untangle.target",
    about: "The untangling stack on the robot PC: `systemctl enable --now untangle.target`.\n\
        Wants= (not Requires=): a process that fails and is restarted must not take the target, \
        and through PartOf= every other process, down with it. The simulated world is not \
        listed: enable untangle-world.service (WantedBy=untangle.target) on a simulation \
        machine only. Nor is the recorder: enable untangle-record.service to record every \
        episode.",
    description: "Cable untangling stack (dVRK)",
};

/// Every process, in start order: producers before their consumers, the planner, which drives
/// an episode, last.
pub static PROCESSES: [&Process; 8] = [
    &WORLD,
    &RECORDER,
    &ARM,
    &CAMERA,
    &PERCEPTION,
    &PERCEPTION_GATEWAY,
    &ROBOT_GATEWAY,
    &PLANNER,
];

/// The process whose binary is `name`.
pub fn by_binary(name: &str) -> Option<&'static Process> {
    PROCESSES.iter().copied().find(|p| p.binary == name)
}

/// The binaries of every process, in start order.
pub fn binaries() -> impl Iterator<Item = &'static str> {
    PROCESSES.iter().map(|p| p.binary)
}

/// The sandbox of the processes that talk UDP to the (simulated) dVRK.
const DVRK_UDP: &[AddressFamily] = &[
    AddressFamily::Unix,
    AddressFamily::Inet,
    AddressFamily::Inet6,
];

pub static WORLD: Process = Process {
    id: Id::World,
    binary: "world",
    unit: "untangle-world.service",
    about: "SIMULATION ONLY: the simulated dVRK (two PSMs speaking the sawSocketStreamer UDP \
        protocol on loopback) and the cable physics. A robot PC with a real dVRK does not enable \
        this unit; on a simulation machine: `systemctl enable untangle-world.service` (it joins \
        untangle.target).",
    description: "simulated world (simulation only)",
    host: Host::Robot,
    two_hosts_only: false,
    sim_only: true,
    on_demand: false,
    ends_episode: false,
    readiness: Readiness::Notify {
        once: "the simulated robot is up and the cable stream open",
    },
    watchdog: Watchdog {
        interval: Duration::from_secs(5),
        fed_from: "its 60 Hz stepping loop",
    },
    restart: RESTART,
    stop_timeout: STOP_TIMEOUT,
    bus: BusUse {
        publishes: &[WORLD_CABLE],
        subscribes: &[],
        serves: &[],
        queries: &[],
    },
    order: Order {
        wants: &[],
        after: &[],
        before: &[Id::Arm, Id::Camera],
        why: Some("The simulated dVRK and cable exist before the arm and the camera use them."),
    },
    unit_args: &[],
    after_stop: None,
    unit_environment: &[],
    realtime: None,
    sandbox: Sandbox {
        address_families: DVRK_UDP,
        address_families_why: "the simulated dVRK's UDP, iceoryx2's event sockets",
        write_execute: WriteExecute::Denied { why: None },
        devices: None,
    },
};

pub static RECORDER: Process = Process {
    id: Id::Recorder,
    binary: "record_proc",
    unit: "untangle-record.service",
    about: "record_proc: every bus stream into one MCAP file (Foxglove's well-known schemas), \
        and, with record.live, the same messages live over the Foxglove WebSocket protocol. \
        Optional: `systemctl enable untangle-record.service` (it joins untangle.target) records \
        every start of the stack into /var/lib/untangle/recordings.",
    description: "recorder (MCAP, Foxglove live view)",
    host: Host::Robot,
    two_hosts_only: false,
    sim_only: false,
    on_demand: true,
    ends_episode: false,
    readiness: Readiness::Notify {
        once: "its file is open with every channel's schema, and its subscriptions are up",
    },
    watchdog: Watchdog {
        interval: Duration::from_secs(5),
        fed_from: "its reactor, woken by every stream and at least every 100 ms",
    },
    restart: RESTART,
    stop_timeout: STOP_TIMEOUT,
    bus: BusUse {
        publishes: &[],
        subscribes: &[
            CAMERA_FRAMES,
            PERCEPTION_ANSWERS,
            ARM_COMMANDS,
            ARM_STATE,
            WORLD_CABLE,
        ],
        serves: &[],
        queries: &[],
    },
    order: Order {
        wants: &[],
        after: &[Id::World],
        before: &[Id::Arm, Id::Camera, Id::Planner],
        why: Some(
            "Up before the processes it records, so an episode is recorded from its start \
            (ordering only: the stack runs the same without it).",
        ),
    },
    unit_args: &["--dir", "/var/lib/untangle/recordings"],
    after_stop: None,
    unit_environment: &[],
    realtime: None,
    sandbox: Sandbox {
        address_families: &[
            AddressFamily::Unix,
            AddressFamily::Inet,
            AddressFamily::Inet6,
        ],
        address_families_why: "iceoryx2's event sockets; TCP for the live Foxglove view",
        write_execute: WriteExecute::Denied { why: None },
        devices: None,
    },
};

pub static ARM: Process = Process {
    id: Id::Arm,
    binary: "arm_proc",
    unit: "untangle-arm.service",
    about: "arm_proc: the 1 kHz loop streaming servo_jp to the dVRK (or the simulated one) over \
        UDP.",
    description: "arm (1 kHz loop, dVRK over UDP)",
    host: Host::Robot,
    two_hosts_only: false,
    sim_only: false,
    on_demand: false,
    ends_episode: false,
    readiness: Readiness::Notify {
        once: "the loop thread has started and IPC is open",
    },
    watchdog: Watchdog {
        interval: Duration::from_secs(2),
        fed_from: "the 100 Hz IPC thread, never the 1 kHz loop (no added system calls there), \
            and only while the loop's tick count advances: a stalled loop is restarted",
    },
    restart: RESTART,
    stop_timeout: STOP_TIMEOUT,
    bus: BusUse {
        publishes: &[ARM_STATE],
        subscribes: &[ARM_COMMANDS],
        serves: &[],
        queries: &[],
    },
    order: Order {
        wants: &[],
        after: &[Id::World],
        before: &[],
        why: Some(
            "Ordering only: on a simulation machine the simulated dVRK comes first; on the robot \
            PC the world unit is not enabled and this is a no-op.",
        ),
    },
    unit_args: &[],
    after_stop: None,
    unit_environment: &[],
    realtime: Some(Realtime {
        policy: "fifo",
        process_priority: 50,
        limit_rtprio: 80,
        limit_memlock: "infinity",
        why: "Real time (arm_proc/src/rt.rs): the loop thread itself calls mlockall(MCL_CURRENT \
            | MCL_FUTURE) and sched_setscheduler(SCHED_FIFO, arm.realtime_priority, 80 by \
            default) and pins itself to arm.cpu. LimitMEMLOCK and LimitRTPRIO permit that \
            without root (keep LimitRTPRIO >= arm.realtime_priority). The process starts at \
            SCHED_FIFO CPUSchedulingPriority: its UDP socket threads (the measurements the 30 ms \
            measurement watchdog waits for) and the IPC thread run above every normal task, yet \
            below the loop.",
    }),
    sandbox: Sandbox {
        address_families: DVRK_UDP,
        address_families_why: "the dVRK's UDP, iceoryx2's event sockets",
        write_execute: WriteExecute::Denied { why: None },
        devices: None,
    },
};

pub static CAMERA: Process = Process {
    id: Id::Camera,
    binary: "camera_proc",
    unit: "untangle-camera.service",
    about: "camera_proc: frames written in place into iceoryx2 samples (sim, replay, opencv or \
        pattern).",
    description: "camera",
    host: Host::Robot,
    two_hosts_only: false,
    sim_only: false,
    on_demand: false,
    ends_episode: false,
    readiness: Readiness::Notify {
        once: "its publisher is open",
    },
    watchdog: Watchdog {
        interval: Duration::from_secs(5),
        fed_from: "its frame loop (camera.rate_hz, 30 Hz)",
    },
    restart: RESTART,
    stop_timeout: STOP_TIMEOUT,
    bus: BusUse {
        publishes: &[CAMERA_FRAMES],
        // The sim backend renders the world's cable.
        subscribes: &[WORLD_CABLE],
        serves: &[],
        queries: &[],
    },
    order: Order {
        wants: &[],
        after: &[Id::World],
        before: &[],
        why: Some(
            "The sim backend renders the world's cable (ordering only, see untangle-arm.service).",
        ),
    },
    unit_args: &[],
    after_stop: None,
    unit_environment: &[],
    realtime: None,
    sandbox: Sandbox {
        address_families: &[AddressFamily::Unix, AddressFamily::Netlink],
        address_families_why: "iceoryx2's event sockets; netlink for camera discovery",
        write_execute: WriteExecute::Allowed {
            why: "No MemoryDenyWriteExecute=: OpenCV's videoio reaches cameras through \
                GStreamer, whose ORC compiles code at run time into writable and executable \
                memory.",
        },
        devices: Some(Devices {
            group: "video",
            allow: "char-video4linux rw",
            why: "The opencv backend opens /dev/video*.",
        }),
    },
};

pub static PERCEPTION: Process = Process {
    id: Id::Perception,
    binary: "perception_proc",
    unit: "untangle-perception.service",
    about: "perception_proc: HULK, LOKI, SPiDERMan (ONNX Runtime) and the contour analysis; the \
        planner's query service.",
    description: "perception",
    host: Host::Perception,
    two_hosts_only: false,
    sim_only: false,
    on_demand: false,
    ends_episode: false,
    readiness: Readiness::Notify {
        once: "the three models are loaded and checked and the query service is open",
    },
    watchdog: Watchdog {
        interval: Duration::from_secs(15),
        fed_from: "the service loop, which a query can hold for up to 5 s waiting for its frame \
            plus the model runs: 15 s, not 5",
    },
    restart: RESTART,
    stop_timeout: STOP_TIMEOUT,
    bus: BusUse {
        publishes: &[PERCEPTION_ANSWERS],
        subscribes: &[CAMERA_FRAMES],
        serves: &[PERCEPTION_QUERY],
        queries: &[],
    },
    order: Order {
        wants: &[Id::Camera],
        after: &[Id::Camera],
        before: &[],
        why: Some(
            "Wants= and After= rather than Requires=: with Requires=, a camera that fails and is \
            restarted would stop (and not restart) perception; perception survives a camera \
            restart by itself (a dead camera shows as stale frames).",
        ),
    },
    unit_args: &[],
    after_stop: None,
    unit_environment: &[("ORT_DYLIB_PATH", "/opt/untangle/lib/libonnxruntime.so")],
    realtime: None,
    sandbox: Sandbox {
        address_families: &[AddressFamily::Unix],
        address_families_why: "iceoryx2's event sockets only",
        write_execute: WriteExecute::Denied {
            why: Some(
                "ONNX Runtime's CPU kernels are compiled ahead of time (no JIT), and neither its \
                library nor OpenCV's need an executable stack or text relocations.",
            ),
        },
        devices: None,
    },
};

/// The sandbox of the gateways: Zenoh over TCP, iceoryx2's event sockets.
const ZENOH_TCP: &[AddressFamily] = &[
    AddressFamily::Unix,
    AddressFamily::Inet,
    AddressFamily::Inet6,
];

pub static PERCEPTION_GATEWAY: Process = Process {
    id: Id::PerceptionGateway,
    binary: "perception_gateway",
    unit: "untangle-perception-gateway.service",
    about: "TWO HOSTS ONLY (hosts.mode = \"two\"), on the perception PC: answers the robot PC's \
        gateway over Zenoh. Each query arrives with the frame it names, which it publishes on \
        this PC's frame stream before it asks perception_proc; an answer is sent once per \
        query, and a query sent again is answered from the answers kept.",
    description: "perception PC's gateway (two hosts only)",
    host: Host::Perception,
    two_hosts_only: true,
    sim_only: false,
    on_demand: false,
    ends_episode: false,
    readiness: Readiness::Notify {
        once: "its Zenoh queryable is declared and the query client and frame stream are open",
    },
    watchdog: Watchdog {
        interval: Duration::from_secs(15),
        fed_from: "its query loop, which one query holds for up to perception's answer (its \
            frame wait plus the model runs): 15 s, as perception's",
    },
    restart: RESTART,
    stop_timeout: STOP_TIMEOUT,
    bus: BusUse {
        publishes: &[CAMERA_FRAMES],
        subscribes: &[],
        serves: &[],
        queries: &[PERCEPTION_QUERY],
    },
    order: Order {
        wants: &[],
        after: &[Id::Perception],
        before: &[],
        why: Some("It asks perception_proc, so it comes up after it (ordering only)."),
    },
    unit_args: &[],
    after_stop: None,
    unit_environment: &[],
    realtime: None,
    sandbox: Sandbox {
        address_families: ZENOH_TCP,
        address_families_why: "Zenoh over TCP to the robot PC, iceoryx2's event sockets",
        write_execute: WriteExecute::Denied { why: None },
        devices: None,
    },
};

pub static ROBOT_GATEWAY: Process = Process {
    id: Id::RobotGateway,
    binary: "robot_gateway",
    unit: "untangle-robot-gateway.service",
    about: "TWO HOSTS ONLY (hosts.mode = \"two\"), on the robot PC: serves the planner's \
        perception queries in perception_proc's place and carries each over Zenoh to the \
        perception PC with the one frame it names (never the 30 Hz stream). A query the link \
        cannot carry in time is refused with the reason, and the planner asks again.",
    description: "robot PC's gateway (two hosts only)",
    host: Host::Robot,
    two_hosts_only: true,
    sim_only: false,
    on_demand: false,
    ends_episode: false,
    readiness: Readiness::Notify {
        once: "its query service and frame subscription are open and its Zenoh session is up",
    },
    watchdog: Watchdog {
        interval: Duration::from_secs(15),
        fed_from: "its service loop, which one query holds for up to its frame wait plus the \
            answer's round trip: 15 s, as perception's",
    },
    restart: RESTART,
    stop_timeout: STOP_TIMEOUT,
    bus: BusUse {
        publishes: &[],
        subscribes: &[CAMERA_FRAMES],
        serves: &[PERCEPTION_QUERY],
        queries: &[],
    },
    order: Order {
        wants: &[],
        after: &[Id::Camera],
        before: &[Id::Planner],
        why: Some(
            "Before the planner, which queries it; not wanted by it (a robot PC with perception \
            beside the arm has no gateway to start).",
        ),
    },
    unit_args: &[],
    after_stop: None,
    unit_environment: &[],
    realtime: None,
    sandbox: Sandbox {
        address_families: ZENOH_TCP,
        address_families_why: "Zenoh over TCP to the perception PC, iceoryx2's event sockets",
        write_execute: WriteExecute::Denied { why: None },
        devices: None,
    },
};

pub static PLANNER: Process = Process {
    id: Id::Planner,
    binary: "planner_proc",
    unit: "untangle-planner.service",
    about: "planner_proc: the episode (Algorithm 1). Its exit with status 0 ends the episode; \
        the other services keep running (the arm holds), and `systemctl start \
        untangle-planner.service` runs the next one. A non-zero exit is a failure and is \
        restarted.",
    description: "planner (one episode)",
    host: Host::Robot,
    two_hosts_only: false,
    sim_only: false,
    on_demand: false,
    ends_episode: true,
    readiness: Readiness::Notify {
        once: "the arm answers",
    },
    watchdog: Watchdog {
        interval: Duration::from_secs(10),
        fed_from: "a thread, while the episode loop's heartbeat is younger than its longest \
            wait for a primitive (90 s): a planner stuck longer is restarted and resumes from \
            its journal (planner_proc/src/notify.rs)",
    },
    restart: RESTART,
    stop_timeout: STOP_TIMEOUT,
    bus: BusUse {
        publishes: &[ARM_COMMANDS],
        subscribes: &[ARM_STATE, CAMERA_FRAMES],
        serves: &[],
        queries: &[PERCEPTION_QUERY],
    },
    order: Order {
        wants: &[Id::Arm, Id::Perception],
        after: &[Id::Arm, Id::Perception],
        before: &[],
        why: Some(
            "Wants=/After= rather than Requires= (see untangle-perception.service): a restarted \
            arm or perception must not stop the planner mid-episode.",
        ),
    },
    unit_args: &["--run-dir", "/var/lib/untangle/episode"],
    after_stop: Some(StopCommand {
        binary: "report",
        args: &["/var/lib/untangle/episode"],
        why: "The planner does not draw its report: `report` draws it from the run directory \
            whenever the planner stops, so on the robot PC each finished episode gets its report.",
    }),
    unit_environment: &[],
    realtime: None,
    sandbox: Sandbox {
        address_families: &[AddressFamily::Unix],
        address_families_why: "iceoryx2's event sockets only",
        write_execute: WriteExecute::Denied { why: None },
        devices: None,
    },
};

#[cfg(test)]
mod tests {
    use super::*;

    fn roles(service: &str, layout: Layout) -> (Vec<&'static str>, Vec<&'static str>) {
        let mut providers = vec![];
        let mut users = vec![];
        for p in PROCESSES.iter().filter(|p| p.runs_in(layout)) {
            let b = &p.bus;
            if b.publishes.contains(&service) || b.serves.contains(&service) {
                providers.push(p.binary);
            }
            if b.subscribes.contains(&service) || b.queries.contains(&service) {
                users.push(p.binary);
            }
        }
        (providers, users)
    }

    #[test]
    fn every_service_has_one_provider_and_a_user() {
        for service in bus::services::ALL {
            let (providers, users) = roles(service, Layout::OneHost);
            assert_eq!(
                providers.len(),
                1,
                "{service}: one publisher or server, not {providers:?}"
            );
            assert!(!users.is_empty(), "{service}: nobody subscribes or queries");
            assert!(
                !providers.iter().any(|p| users.contains(p)),
                "{service}: a process talks to itself"
            );
        }
    }

    #[test]
    fn on_each_of_two_hosts_what_a_process_uses_has_its_one_provider_there() {
        for host in [Host::Robot, Host::Perception] {
            let layout = Layout::TwoHosts(host);
            for service in bus::services::ALL {
                let (providers, users) = roles(service, layout);
                assert!(
                    providers.len() <= 1,
                    "{service} on the {} PC: {providers:?}",
                    host.name()
                );
                if !users.is_empty() && !NOT_CARRIED.contains(service) {
                    assert_eq!(
                        providers.len(),
                        1,
                        "{service} on the {} PC: {users:?} use it, nobody provides it",
                        host.name()
                    );
                }
            }
        }
        // The gateways only where the stack spans two PCs; the arm loop stays with the robot.
        assert!(!ROBOT_GATEWAY.runs_in(Layout::OneHost));
        assert!(ARM.runs_in(Layout::TwoHosts(Host::Robot)));
        assert!(!ARM.runs_in(Layout::TwoHosts(Host::Perception)));
        assert!(PERCEPTION.runs_in(Layout::OneHost));
        let perception_pc: Vec<_> = PROCESSES
            .iter()
            .filter(|p| p.runs_in(Layout::TwoHosts(Host::Perception)))
            .map(|p| p.binary)
            .collect();
        assert_eq!(perception_pc, ["perception_proc", "perception_gateway"]);
    }

    #[test]
    fn the_graph_names_only_known_services_each_in_one_kind() {
        for p in PROCESSES {
            let b = &p.bus;
            let streams = b.publishes.iter().chain(b.subscribes);
            let queries = b.serves.iter().chain(b.queries);
            for s in streams.clone().chain(queries.clone()) {
                assert!(bus::services::ALL.contains(s), "{}: {s} unknown", p.binary);
            }
            // A service is a stream or a query, never both.
            for s in streams {
                for q in PROCESSES
                    .iter()
                    .flat_map(|o| o.bus.serves.iter().chain(o.bus.queries))
                {
                    assert_ne!(s, q, "{s} is both a stream and a query");
                }
            }
        }
    }

    #[test]
    fn the_start_order_follows_the_unit_ordering() {
        let position = |id: Id| PROCESSES.iter().position(|p| p.id == id).unwrap();
        for (i, p) in PROCESSES.iter().enumerate() {
            for earlier in p.order.after.iter().chain(p.order.wants) {
                assert!(
                    position(*earlier) < i,
                    "{} starts before {earlier:?}",
                    p.binary
                );
            }
            for later in p.order.before {
                assert!(position(*later) > i, "{} starts after {later:?}", p.binary);
            }
            // Wanted means ordered too: Wants= alone starts both at once.
            for wanted in p.order.wants {
                assert!(p.order.after.contains(wanted), "{}: {wanted:?}", p.binary);
            }
        }
    }

    #[test]
    fn ids_names_and_units_are_one_to_one() {
        for (i, p) in PROCESSES.iter().enumerate() {
            assert!(std::ptr::eq(p.id.process(), *p), "{}", p.binary);
            assert!(std::ptr::eq(by_binary(p.binary).unwrap(), *p));
            assert!(
                p.unit.starts_with("untangle-") && p.unit.ends_with(".service"),
                "{}",
                p.unit
            );
            for q in &PROCESSES[i + 1..] {
                assert_ne!(p.id, q.id);
                assert_ne!(p.binary, q.binary);
                assert_ne!(p.unit, q.unit);
            }
        }
        assert_eq!(by_binary("planner"), None);
        assert_eq!(
            PROCESSES.iter().filter(|p| p.ends_episode).count(),
            1,
            "one process ends the episode"
        );
    }

    #[test]
    fn only_the_arm_takes_real_time() {
        for p in PROCESSES {
            assert_eq!(p.realtime.is_some(), p.id == Id::Arm, "{}", p.binary);
        }
        let rt = ARM.realtime.as_ref().unwrap();
        assert!(rt.process_priority < rt.limit_rtprio);
    }
}
