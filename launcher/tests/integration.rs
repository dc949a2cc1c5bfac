//! The crate's integration tests as one test binary: libtest runs the tests of every file
//! side by side on the machine's cores (one binary per file ran the files one after
//! another, and each linked the whole stack's libraries again). Each file is a module;
//! their tests run as `cargo test -p launcher --test integration <file>::`.

mod common;
mod launcher;
mod no_cable;
mod planner_kill;
mod register;
mod systemd_units;
