//! The crate's integration tests as one test binary: libtest runs the tests of every file
//! side by side on the machine's cores (one binary per file ran the files one after
//! another, and each linked the whole stack's libraries again). Each file is a module;
//! their tests run as `cargo test -p arm_proc --test integration <file>::`.
//! A file that cannot share a process keeps a target of its own (Cargo.toml).

mod common;
mod crtk_peer;
mod dry_run;
mod link_forger;
mod planner_death;
mod primitives_on_sim;
mod refuses_bad_commands;
mod sigkill_restart;
mod silent_robot;
mod socket_backend;
