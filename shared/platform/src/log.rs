//! The processes' log: `tracing` events printed one line each, in the compact form the stack
//! has always printed (`planner_proc: episode 3 over: ...`), with the level named when it is
//! not plain information (`arm_proc: warning: ...`). Everything goes to stderr, which systemd's
//! journal and the launcher both capture. `UNTANGLE_LOG` picks the levels, with the syntax of
//! tracing-subscriber's `Targets` (`debug`, or `info,perception_proc=debug`); default `info`,
//! also for the targets a value does not name (`perception_proc=debug` keeps the others at info).

use std::fmt;

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::Targets;
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::prelude::*;
use tracing_subscriber::registry::LookupSpan;

/// The environment variable that sets the log levels.
pub const LOG_ENV: &str = "UNTANGLE_LOG";

/// One line per event: `process: [level: ]message key=value ...`.
pub struct CompactLine {
    process: &'static str,
}

impl CompactLine {
    pub fn new(process: &'static str) -> Self {
        Self { process }
    }
}

impl<S, N> FormatEvent<S, N> for CompactLine
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> fmt::Result {
        write!(
            writer,
            "{}: {}",
            self.process,
            level_prefix(*event.metadata().level())
        )?;
        ctx.field_format().format_fields(writer.by_ref(), event)?;
        writeln!(writer)
    }
}

/// Information reads as plain text, as the stack's lines always did; anything else says what it is.
fn level_prefix(level: Level) -> &'static str {
    match level {
        Level::ERROR => "error: ",
        Level::WARN => "warning: ",
        Level::INFO => "",
        Level::DEBUG => "debug: ",
        Level::TRACE => "trace: ",
    }
}

/// The levels from `UNTANGLE_LOG`, or `info`; a value that does not parse falls back to `info`
/// and says so, rather than silencing the process.
fn filter_from_env() -> (Targets, Option<String>) {
    filter_from(std::env::var(LOG_ENV).ok().as_deref())
}

/// [`filter_from_env`] for the variable's value. `Targets` drops every target a value does not
/// name when it gives no bare level: `perception_proc=debug` alone would then hide the other
/// targets' warnings and errors (stack_config's, platform's), so those stay at info.
fn filter_from(spec: Option<&str>) -> (Targets, Option<String>) {
    match spec {
        Some(spec) if !spec.trim().is_empty() => match spec.parse::<Targets>() {
            Ok(targets) if targets.default_level().is_none() => {
                (targets.with_default(Level::INFO), None)
            }
            Ok(targets) => (targets, None),
            Err(e) => (
                Targets::new().with_default(Level::INFO),
                Some(format!(
                    "{LOG_ENV}={spec:?} not understood ({e}); logging at info"
                )),
            ),
        },
        _ => (Targets::new().with_default(Level::INFO), None),
    }
}

/// Installs the process's logger (once; later calls do nothing). Call first thing in `main`.
pub fn init(process: &'static str) {
    let (filter, complaint) = filter_from_env();
    // A stderr that cannot be written (the reader of its pipe gone) must not stop a process
    // halfway, nor have each event complain about it on that same stderr: the line is dropped.
    let layer = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .log_internal_errors(false)
        // Plain lines for the journal and the launcher's pipes, whichever crate asks for colour
        // (the gateways' Zenoh turns tracing-subscriber's ANSI feature on).
        .with_ansi(false)
        .event_format(CompactLine::new(process));
    if tracing_subscriber::registry()
        .with(layer.with_filter(filter))
        .try_init()
        .is_ok()
        && let Some(complaint) = complaint
    {
        tracing::warn!("{complaint}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::sync::{Arc, Mutex};

    #[derive(Clone, Default)]
    struct Captured(Arc<Mutex<Vec<u8>>>);

    impl Write for Captured {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn lines_read_like_the_stack_always_printed_them() {
        let out = Captured::default();
        let sink = out.clone();
        let subscriber = tracing_subscriber::registry().with(
            tracing_subscriber::fmt::layer()
                .with_writer(move || sink.clone())
                .event_format(CompactLine::new("planner_proc")),
        );
        tracing::subscriber::with_default(subscriber, || {
            tracing::info!("episode 3 over: untangled");
            tracing::warn!(step = 2, "perception failed");
            tracing::error!("arm failed");
        });
        let text = String::from_utf8(out.0.lock().unwrap().clone()).unwrap();
        assert_eq!(
            text,
            "planner_proc: episode 3 over: untangled\n\
             planner_proc: warning: perception failed step=2\n\
             planner_proc: error: arm failed\n"
        );
    }

    #[test]
    fn levels_come_from_the_targets_syntax() {
        let t: Targets = "warn,perception_proc=debug".parse().unwrap();
        assert!(t.would_enable("perception_proc::service", &Level::DEBUG));
        assert!(!t.would_enable("planner_proc", &Level::INFO));
    }

    #[test]
    fn unnamed_targets_stay_at_info_and_a_bad_value_falls_back_to_info() {
        let (t, complaint) = filter_from(Some("perception_proc=debug"));
        assert!(complaint.is_none());
        assert!(t.would_enable("perception_proc::service", &Level::DEBUG));
        assert!(t.would_enable("stack_config::cli", &Level::INFO));
        assert!(!t.would_enable("stack_config::cli", &Level::DEBUG));

        let (t, complaint) = filter_from(Some("warn,perception_proc=debug"));
        assert!(complaint.is_none());
        assert!(!t.would_enable("planner_proc", &Level::INFO));

        for unset in [None, Some(""), Some("  ")] {
            let (t, complaint) = filter_from(unset);
            assert!(complaint.is_none());
            assert!(t.would_enable("planner_proc", &Level::INFO));
            assert!(!t.would_enable("planner_proc", &Level::DEBUG));
        }

        let (t, complaint) = filter_from(Some("perception_proc=loud"));
        assert!(complaint.is_some_and(|c| c.contains("not understood")));
        assert!(t.would_enable("perception_proc", &Level::INFO));
    }
}
