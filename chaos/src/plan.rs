//! The campaign's schedule, drawn from its seed before anything runs: which process gets which
//! fault, in which order, after how long a pause; and which episodes run their robot link
//! through the faulty datagram proxy. The same seed and options give the same schedule, so a
//! campaign that found something replays.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A process of the stack a fault can hit (its binary name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Target {
    World,
    Arm,
    Camera,
    Perception,
    Planner,
    /// The robot PC as a whole: the launcher and every process it started, at once (a power
    /// cut). Not one of the processes of [`Target::ALL`].
    RobotHost,
}

impl Target {
    pub const ALL: [Target; 5] = [
        Target::World,
        Target::Arm,
        Target::Camera,
        Target::Perception,
        Target::Planner,
    ];

    /// The binary, as the launcher names it in its lines (the robot host: its launcher).
    pub fn binary(self) -> &'static str {
        match self {
            Target::World => "world",
            Target::Arm => "arm_proc",
            Target::Camera => "camera_proc",
            Target::Perception => "perception_proc",
            Target::Planner => "planner_proc",
            Target::RobotHost => "launcher",
        }
    }

    /// The name in the campaign's table and lines.
    pub fn name(self) -> &'static str {
        match self {
            Target::RobotHost => "robot host (launcher and all)",
            process => process.binary(),
        }
    }

    pub fn from_binary(name: &str) -> Option<Target> {
        Target::ALL.into_iter().find(|t| t.binary() == name)
    }
}

/// What is done to the process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FaultKind {
    /// SIGKILL.
    Kill,
    /// SIGSTOP for longer than the process's watchdog, then SIGCONT.
    Stop,
    /// SIGKILL to the launcher and every process of the host at once, while a primitive is in
    /// flight; then the launcher started again on the same run folder, as systemd does when the
    /// robot PC boots again.
    PowerCut,
}

impl FaultKind {
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Kill => "SIGKILL",
            FaultKind::Stop => "SIGSTOP",
            FaultKind::PowerCut => "power cut",
        }
    }
}

/// One fault of the schedule: done `delay_s` after the stack is up again (every process
/// ready) following the fault before it, or after the episode's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    pub target: Target,
    pub kind: FaultKind,
    pub delay_s: f64,
    /// A power cut: at least this long into the primitive in flight once the pause is over
    /// (a primitive that ends sooner is let be, and the next one taken). 0 for the others.
    pub into_primitive_s: f64,
}

/// What the datagram proxy does to the robot link, per datagram and direction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkFaults {
    /// Probabilities, each in [0, 1].
    pub drop: f64,
    pub duplicate: f64,
    pub reorder: f64,
    pub bitflip: f64,
    /// A silent robot: (seconds after the stack is up, seconds) nothing passes either way.
    pub silence: Option<(f64, f64)>,
}

impl LinkFaults {
    pub fn describe(&self) -> String {
        let mut parts = vec![];
        for (name, p) in [
            ("drop", self.drop),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
            ("bit-flip", self.bitflip),
        ] {
            if p > 0.0 {
                parts.push(format!("{name} {:.1} %", p * 100.0));
            }
        }
        if let Some((at, len)) = self.silence {
            parts.push(format!("silent {len:.1} s at {at:.1} s"));
        }
        if parts.is_empty() {
            "pass-through".into()
        } else {
            parts.join(", ")
        }
    }
}

/// A power cut comes this far into a primitive, seconds, drawn uniformly: from the command's
/// first goals to well inside a motion (the simulated primitives take 6-13 s).
pub const INTO_PRIMITIVE_S: (f64, f64) = (0.1, 6.0);

/// What the options ask for.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOptions {
    pub seed: u64,
    pub targets: Vec<Target>,
    pub kills_per_target: u32,
    pub stops_per_target: u32,
    /// Power cuts of the robot host, shuffled among the process faults.
    pub power_cuts: u32,
    /// Episodes whose link goes through the proxy, with `link` and no process fault.
    pub udp_runs: u32,
    pub link: LinkFaults,
    /// A pause before each fault is drawn uniformly from this range, seconds.
    pub delay_s: (f64, f64),
    /// Every episode's link goes through the proxy with `link` (the short run in the suite:
    /// kills and a lossy link at once).
    pub link_always: bool,
}

/// The whole campaign's faults, in the order they are done, and its UDP runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub faults: Vec<Fault>,
    /// Each UDP run's link faults (a silence drawn per run).
    pub udp_runs: Vec<LinkFaults>,
}

/// Draws the schedule: every (target, kind) the options ask for, shuffled, each with its pause.
pub fn draw(options: &PlanOptions) -> Plan {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut faults = vec![];
    for &target in &options.targets {
        for (kind, n) in [
            (FaultKind::Kill, options.kills_per_target),
            (FaultKind::Stop, options.stops_per_target),
        ] {
            for _ in 0..n {
                faults.push(Fault {
                    target,
                    kind,
                    delay_s: 0.0,
                    into_primitive_s: 0.0,
                });
            }
        }
    }
    for _ in 0..options.power_cuts {
        faults.push(Fault {
            target: Target::RobotHost,
            kind: FaultKind::PowerCut,
            delay_s: 0.0,
            into_primitive_s: 0.0,
        });
    }
    faults.shuffle(&mut rng);
    let (lo, hi) = options.delay_s;
    for f in &mut faults {
        f.delay_s = if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        };
        if f.kind == FaultKind::PowerCut {
            f.into_primitive_s = rng.random_range(INTO_PRIMITIVE_S.0..INTO_PRIMITIVE_S.1);
        }
    }
    let udp_runs = (0..options.udp_runs)
        .map(|_| {
            let mut link = options.link;
            if let Some((_, len)) = link.silence {
                link.silence = Some((rng.random_range(2.0..8.0), len));
            }
            link
        })
        .collect();
    Plan { faults, udp_runs }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(seed: u64) -> PlanOptions {
        PlanOptions {
            seed,
            targets: Target::ALL.to_vec(),
            kills_per_target: 3,
            stops_per_target: 1,
            power_cuts: 2,
            udp_runs: 2,
            link: LinkFaults {
                drop: 0.01,
                silence: Some((0.0, 1.5)),
                ..Default::default()
            },
            delay_s: (1.0, 4.0),
            link_always: false,
        }
    }

    #[test]
    fn the_schedule_holds_every_fault_asked_for_in_a_seeded_order() {
        let plan = draw(&options(7));
        assert_eq!(plan.faults.len(), 22);
        let cuts = plan.faults.iter().filter(|f| f.kind == FaultKind::PowerCut);
        assert_eq!(cuts.clone().count(), 2);
        assert!(cuts.clone().all(|f| f.target == Target::RobotHost));
        let (lo, hi) = INTO_PRIMITIVE_S;
        assert!(cuts.clone().all(|f| (lo..hi).contains(&f.into_primitive_s)));
        assert!(
            plan.faults
                .iter()
                .filter(|f| f.kind != FaultKind::PowerCut)
                .all(|f| f.into_primitive_s == 0.0)
        );
        for t in Target::ALL {
            let of = |k| {
                plan.faults
                    .iter()
                    .filter(|f| f.target == t && f.kind == k)
                    .count()
            };
            assert_eq!((of(FaultKind::Kill), of(FaultKind::Stop)), (3, 1), "{t:?}");
        }
        assert!(plan.faults.iter().all(|f| (1.0..4.0).contains(&f.delay_s)));
        assert_eq!(plan.udp_runs.len(), 2);
        assert!(plan.udp_runs.iter().all(|l| l.silence.unwrap().1 == 1.5));
        // Replays from its seed; another seed, another order.
        assert_eq!(draw(&options(7)), plan);
        assert_ne!(draw(&options(8)).faults, plan.faults);
    }

    #[test]
    fn binaries_name_their_targets() {
        for t in Target::ALL {
            assert_eq!(Target::from_binary(t.binary()), Some(t));
        }
        assert_eq!(
            Target::from_binary("launcher"),
            None,
            "the host is not a process of the set"
        );
    }
}
