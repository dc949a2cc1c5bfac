//! The report's latency section: per perception stage the median, p90 and maximum over the
//! episode's steps with the budget flags, and the arm's time per primitive. The quantiles are
//! the `stats` crate's, the same a benchmark or an evaluation table reports.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use journal::TimingsRecord;

use crate::episode::Episode;
use crate::markdown::{cell, join_counts};

impl Episode {
    pub(crate) fn write_latency(&self, md: &mut String) -> std::fmt::Result {
        writeln!(md, "## Latency\n")?;
        writeln!(
            md,
            "Over the episode's steps; a stage reporting 0 ms did not run and is not counted. \
             Median of the samples; p90 by nearest rank.\n"
        )?;
        writeln!(
            md,
            "| stage | count | median ms | p90 ms | max ms | over budget |"
        )?;
        writeln!(md, "|---|---:|---:|---:|---:|---:|")?;
        type Pick = fn(&TimingsRecord) -> f64;
        let stages: [(&str, &str, Pick); 6] = [
            ("HULK", "hulk", |t| t.hulk),
            ("LOKI", "loki", |t| t.loki),
            ("density (SPiDERMan)", "density", |t| t.density),
            ("contour", "contour", |t| t.contour),
            ("total (capture to answer)", "total", |t| t.total),
            ("perception round trip (planner)", "round_trip", |t| {
                t.round_trip
            }),
        ];
        for (label, key, pick) in stages {
            let samples: Vec<f64> = self
                .steps
                .iter()
                .map(|s| pick(&s.perception.timings_ms))
                .filter(|v| v.is_finite() && *v > 0.0)
                .collect();
            let over = self
                .steps
                .iter()
                .filter(|s| {
                    s.perception
                        .over_budget
                        .iter()
                        .any(|b| b.eq_ignore_ascii_case(key))
                })
                .count();
            let stats = Stats::of(&samples);
            writeln!(
                md,
                "| {label} | {} | {} | {} | {} | {over} |",
                samples.len(),
                opt_ms(stats.map(|s| s.median)),
                opt_ms(stats.map(|s| s.p90)),
                opt_ms(stats.map(|s| s.max)),
            )?;
        }
        self.write_decision_latency(md)?;
        let mut flags = BTreeMap::<&str, usize>::new();
        for s in &self.steps {
            for b in &s.perception.over_budget {
                *flags.entry(b.as_str()).or_default() += 1;
            }
        }
        if flags.is_empty() {
            writeln!(md, "\nBudget flags: none.\n")?;
        } else {
            writeln!(
                md,
                "\nBudget flags: {}.\n",
                join_counts(flags.iter().map(|(k, n)| (k.to_string(), *n)))
            )?;
        }

        writeln!(md, "Arm time per primitive (steps with an outcome):\n")?;
        writeln!(md, "| primitive | count | median s | max s | total s |")?;
        writeln!(md, "|---|---:|---:|---:|---:|")?;
        let mut by_kind = BTreeMap::<&str, Vec<f64>>::new();
        for s in &self.steps {
            if let Some((.., arm_s)) = &s.outcome {
                by_kind
                    .entry(s.command.primitive.as_str())
                    .or_default()
                    .push(*arm_s);
            }
        }
        let mut all = Vec::new();
        for (kind, times) in &by_kind {
            all.extend_from_slice(times);
            let st = Stats::of(times);
            writeln!(
                md,
                "| {} | {} | {} | {} | {:.1} |",
                cell(kind),
                times.len(),
                opt_s(st.map(|s| s.median)),
                opt_s(st.map(|s| s.max)),
                times.iter().sum::<f64>()
            )?;
        }
        let st = Stats::of(&all);
        writeln!(
            md,
            "| **all** | {} | {} | {} | {:.1} |\n",
            all.len(),
            opt_s(st.map(|s| s.median)),
            opt_s(st.map(|s| s.max)),
            all.iter().sum::<f64>()
        )?;
        Ok(())
    }
}

impl Episode {
    /// Decision latency: from the capture of the frame a command is based on to the command
    /// leaving the planner (perception, the decision, the journal's Sent record), over the
    /// commands this episode sent.
    fn write_decision_latency(&self, md: &mut String) -> std::fmt::Result {
        let samples = stats::sorted(self.steps.iter().filter_map(|s| s.decision_ms).collect());
        match (
            stats::median(&samples),
            stats::nearest_rank(&samples, 0.99),
            samples.last(),
        ) {
            (Some(p50), Some(p99), Some(max)) => writeln!(
                md,
                "\nDecision latency (frame capture to the command leaving the planner), over {} \
                 commands sent: **p50 {p50:.1} ms, p99 {p99:.1} ms** (max {max:.1} ms).",
                samples.len()
            ),
            _ => writeln!(
                md,
                "\nDecision latency: no command was sent in this run (none measured)."
            ),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Stats {
    median: f64,
    p90: f64,
    max: f64,
}

impl Stats {
    /// Median (the mean of the middle two for an even count), p90 by nearest rank, maximum,
    /// by the stack's one quantile definition; `None` for no samples.
    fn of(samples: &[f64]) -> Option<Stats> {
        let sorted = stats::sorted(samples.to_vec());
        Some(Stats {
            median: stats::median(&sorted)?,
            p90: stats::nearest_rank(&sorted, 0.9)?,
            max: *sorted.last()?,
        })
    }
}

fn opt_ms(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.1}"))
}

fn opt_s(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.1}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_median_p90_by_nearest_rank_and_max() {
        assert_eq!(Stats::of(&[]), None);
        let s = Stats::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((s.median, s.p90, s.max), (2.5, 4.0, 4.0));
        let ten: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(Stats::of(&ten).unwrap().p90, 9.0);
    }
}
