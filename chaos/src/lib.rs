//! The fault-injection campaign over the whole process set: episodes run through the launcher
//! while processes are killed (SIGKILL) or stopped past their watchdog (SIGSTOP, then SIGCONT)
//! at seeded random times, and the robot link goes through a proxy that loses, repeats,
//! reorders and corrupts datagrams or falls silent. The robot side keeps the score: the
//! simulated dVRK's safety monitor, arm_proc's executed command ids, the journal, the shared
//! memory. A forger on the robot PC tries to take the robot link over (`forger`). `chaos --help` says how to run one; the README says how to read its table.

pub mod episode;
pub mod forger;
pub mod plan;
pub mod proxy;
pub mod report;
