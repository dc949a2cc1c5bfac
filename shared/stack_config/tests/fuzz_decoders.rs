//! Fuzzing of the configuration reader, `StackConfig::from_toml_str`: the file is written by
//! people, so any text must give a typed `ConfigError` or a configuration that keeps the rules
//! the reader states (ranges, the rules across keys), never a panic. Inputs are the shipped
//! file mutated: a value replaced by a random TOML value (NaN, infinite, huge, of another
//! type), a number scaled (so that most files stay readable and reach the rules across keys and
//! the reach check), lines deleted, duplicated, swapped or renamed, bytes flipped; and random
//! text. The short run is part of the suite; the `*_million` test runs 10^6 cases, in release:
//! `cargo test --release -p stack_config --test fuzz_decoders -- --ignored --test-threads 1`.

use std::sync::LazyLock;

use bus::messages::{FRAME_HEIGHT, FRAME_WIDTH};
use proptest::prelude::*;
use stack_config::{ConfigError, DEFAULT_TOML, StackConfig};
use test_support::fuzz::{MILLION, config, number_spans};

/// Few: a file that passes costs about 4 ms in release (the reach check), 200 ms in debug.
const SUITE_CASES: u32 = 30;

static DEFAULT_LINES: LazyLock<Vec<String>> =
    LazyLock::new(|| DEFAULT_TOML.lines().map(str::to_string).collect());

/// A TOML value, or something standing where one should.
fn toml_value() -> impl Strategy<Value = String> {
    let number = prop_oneof![
        3 => (-1e4f64..1e4).prop_map(|v| format!("{v:?}")),
        2 => (-2i64..2000).prop_map(|v| v.to_string()),
        1 => any::<i64>().prop_map(|v| v.to_string()),
        1 => any::<f64>()
            .prop_filter("TOML writes these by name", |v| v.is_finite())
            .prop_map(|v| format!("{v:?}")),
        1 => prop::sample::select(vec![
            "nan", "+nan", "-nan", "inf", "+inf", "-inf", "1e309", "-1e309", "1e-400", "0.0",
            "-0.0", "0", "-0", "9223372036854775807", "9223372036854775808",
            "-9223372036854775808", "18446744073709551615", "1.7976931348623157e308", "0x7f",
            "0o17", "0b101", "1_000", "1__0", "01", "1.", ".5", "1e", "5e-324",
        ])
        .prop_map(str::to_string),
    ];
    let string = prop_oneof![
        2 => prop::sample::select(vec![
            "sim", "robot", "socket", "replay", "opencv", "pattern", "H", "H+L", "H+S",
            "H+L+S", "untangle", "127.0.0.1", "127.0.0.1:48051", "127.0.0.1:48052", "0.0.0.0",
            "0.0.0.0:1", "[::1]:9", "[::]:5", "::1", "10.0.0.5:48061", "127.0.0.1:0",
            "localhost", "", "../x", "UNTANGLE",
        ])
        .prop_map(|s| format!("{s:?}")),
        1 => "[ -~]{0,40}".prop_map(|s| format!("{s:?}")),
        1 => any::<String>().prop_map(|s| format!("{s:?}")),
        1 => "[0-9.:\\[\\]a-f]{0,24}".prop_map(|s| format!("'{s}'")),
    ];
    let leaf = prop_oneof![
        5 => number,
        2 => string,
        1 => any::<bool>().prop_map(|b| b.to_string()),
        1 => Just("1979-05-27T07:32:00Z".to_string()),
    ];
    leaf.prop_recursive(2, 16, 8, |inner| {
        prop_oneof![
            3 => prop::collection::vec(inner.clone(), 0..8)
                .prop_map(|v| format!("[{}]", v.join(", "))),
            1 => prop::collection::vec(("[a-z_]{1,10}", inner), 0..3).prop_map(|v| {
                let f: Vec<String> = v.iter().map(|(k, x)| format!("{k} = {x}")).collect();
                format!("{{ {} }}", f.join(", "))
            }),
        ]
    })
}

#[derive(Debug, Clone)]
enum Mutation {
    /// The value of the `n`th `key = value` line replaced.
    ReplaceValue(usize, String),
    /// The `m`th number of the `n`th key line multiplied by the factor.
    ScaleNumber(usize, usize, f64),
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    RenameKey(usize, String),
    /// A line of random text inserted.
    InsertLine(usize, String),
    FlipBit(usize, u8),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let factor = prop_oneof![
        4 => 0.5f64..2.0,
        1 => 0.9f64..1.1,
        1 => prop::sample::select(vec![0.0, -1.0, 10.0, 0.1, 1e-9, 1e9, 0.999, 1.001, 1e300]),
    ];
    let line = prop_oneof![
        2 => "[a-z_]{1,20} = [ -~]{0,20}",
        1 => "\\[[a-z_]{0,12}\\]",
        1 => "\\[\\[[a-z_]{0,12}\\]\\]",
        1 => "[ -~]{0,40}",
    ];
    prop_oneof![
        6 => (any::<usize>(), toml_value()).prop_map(|(i, v)| Mutation::ReplaceValue(i, v)),
        6 => (any::<usize>(), any::<usize>(), factor)
            .prop_map(|(i, j, f)| Mutation::ScaleNumber(i, j, f)),
        1 => any::<usize>().prop_map(Mutation::DeleteLine),
        1 => any::<usize>().prop_map(Mutation::DuplicateLine),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(i, j)| Mutation::SwapLines(i, j)),
        1 => (any::<usize>(), "[a-z_]{1,24}").prop_map(|(i, k)| Mutation::RenameKey(i, k)),
        1 => (any::<usize>(), line).prop_map(|(i, l)| Mutation::InsertLine(i, l)),
        1 => (any::<usize>(), 0u8..8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        1 => any::<usize>().prop_map(Mutation::Truncate),
    ]
}

/// `key = value  # comment` split into (key, value span); None for other lines.
fn key_value(line: &str) -> Option<(usize, usize)> {
    let eq = line.find(" = ")?;
    if line.trim_start().starts_with('#') || line.trim_start().starts_with('[') {
        return None;
    }
    let start = eq + 3;
    let mut quoted = false;
    let mut end = line.len();
    for (i, c) in line[start..].char_indices() {
        match c {
            '"' => quoted = !quoted,
            '#' if !quoted => {
                end = start + i;
                break;
            }
            _ => {}
        }
    }
    let end = start + line[start..end].trim_end().len();
    Some((start, end))
}

fn scaled(number: &str, factor: f64) -> String {
    if let Ok(i) = number.parse::<i64>() {
        return ((i as f64 * factor).round() as i64).to_string();
    }
    match number.parse::<f64>() {
        Ok(x) => {
            let y = x * factor;
            if y.is_finite() {
                format!("{y:?}")
            } else {
                "inf".to_string()
            }
        }
        Err(_) => number.to_string(),
    }
}

fn apply(lines: &mut Vec<String>, m: &Mutation) {
    let keyed: Vec<usize> = (0..lines.len())
        .filter(|&i| key_value(&lines[i]).is_some())
        .collect();
    let n = lines.len();
    match m {
        Mutation::ReplaceValue(i, v) if !keyed.is_empty() => {
            let l = &mut lines[keyed[i % keyed.len()]];
            let (s, e) = key_value(l).unwrap();
            l.replace_range(s..e, v);
        }
        Mutation::ScaleNumber(i, j, f) if !keyed.is_empty() => {
            let l = &mut lines[keyed[i % keyed.len()]];
            let (s, e) = key_value(l).unwrap();
            let spans = number_spans(&l.as_bytes()[s..e]);
            if !spans.is_empty() {
                let (a, b) = spans[j % spans.len()];
                let new = scaled(&l[s + a..s + b], *f);
                l.replace_range(s + a..s + b, &new);
            }
        }
        Mutation::DeleteLine(i) if n > 0 => {
            lines.remove(i % n);
        }
        Mutation::DuplicateLine(i) if n > 0 => {
            let l = lines[i % n].clone();
            lines.insert(i % n, l);
        }
        Mutation::SwapLines(i, j) if n > 0 => lines.swap(i % n, j % n),
        Mutation::RenameKey(i, k) if !keyed.is_empty() => {
            let l = &mut lines[keyed[i % keyed.len()]];
            let eq = l.find(" = ").unwrap();
            let indent = l.len() - l.trim_start().len();
            l.replace_range(indent..eq, k);
        }
        Mutation::InsertLine(i, l) => lines.insert(i % (n + 1), l.clone()),
        Mutation::FlipBit(i, b) if n > 0 => {
            let l = &mut lines[i % n];
            if !l.is_empty() {
                let mut bytes = std::mem::take(l).into_bytes();
                let at = (i / n) % bytes.len();
                bytes[at] ^= 1 << b;
                *l = String::from_utf8_lossy(&bytes).into_owned();
            }
        }
        Mutation::Truncate(i) if n > 0 => lines.truncate(i % n),
        _ => {}
    }
}

fn config_text() -> impl Strategy<Value = String> {
    let mutated = prop::collection::vec(mutation(), 1..4).prop_map(|ms| {
        let mut lines = DEFAULT_LINES.clone();
        for m in &ms {
            apply(&mut lines, m);
        }
        lines.join("\n")
    });
    prop_oneof![
        12 => mutated,
        1 => Just(DEFAULT_TOML.to_string()),
        1 => "[ -~\n]{0,200}",
        1 => any::<String>(),
    ]
}

/// The rules the reader states, on a configuration it accepted.
fn check_accepted(c: &StackConfig) {
    let a = &c.arm;
    let floats = [
        c.ipc.frame_deadline_ms,
        c.ipc.arm_state_deadline_ms,
        c.ipc.max_frame_age_ms,
        c.camera.rate_hz,
        c.perception.budget_hulk_ms,
        c.perception.min_end_confidence,
        c.planner.pull_distance_px,
        a.rate_hz,
        a.stream_period_ms,
        a.measurement_timeout_ms,
        a.command_timeout_ms,
        a.spin_us,
        a.approach_tilt_deg,
        a.grasp_height_m,
        a.jaw_open_deg,
        a.jaw_closed_deg,
        a.home_s,
        c.sim_robot.period_ms,
        c.workspace.wall_friction,
        c.calibration_points.table_height_m,
        c.calibration.rms_error_px,
    ];
    assert!(floats.iter().all(|v| v.is_finite()), "{floats:?}");
    assert!(
        a.rcm_m
            .iter()
            .chain(&a.home_m)
            .flatten()
            .all(|v| v.is_finite() && v.abs() <= 1.0)
    );
    let ns = &c.ipc.namespace;
    assert!(!ns.is_empty() && ns.len() <= 32);
    assert!(
        ns.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
    );
    assert!((1..=64).contains(&c.ipc.subscriber_buffer));
    assert!((1..=5).contains(&c.world.tier));
    assert!((0.1..=240.0).contains(&c.camera.rate_hz));
    assert!((10.0..=5_000.0).contains(&a.rate_hz));
    assert!((1..=6).contains(&c.planner.progress_horizon));
    assert!(a.jaw_closed_deg < a.jaw_open_deg);
    assert!(a.spin_us * 1e-3 < 1_000.0 / a.rate_hz);
    assert!(a.stream_period_ms <= a.measurement_timeout_ms);
    assert!(1_000.0 / a.rate_hz <= a.stream_period_ms);
    assert!(c.sim_robot.period_ms < a.measurement_timeout_ms);
    assert_ne!(a.left_listen, a.right_listen);
    for (listen, streamer) in [a.left_listen, a.right_listen].iter().zip(&a.streamers) {
        assert!(!streamer.ip.is_unspecified() && streamer.port != Some(0));
        if listen.ip().is_loopback() {
            assert!(streamer.ip.is_loopback());
        }
    }
    let w = &c.workspace;
    assert!(w.w_l.x < w.w_c.x && w.w_c.x < w.w_r.x);
    let t = w.table;
    assert!(t.x_min < t.x_max && t.y_min < t.y_max);
    assert!(c.calibration.rms_error_px <= c.calibration_points.max_rms_error_px);
    for (x, y) in [(t.x_min, t.y_min), (t.x_max, t.y_max)] {
        let [u, v] = c.calibration.table_to_pixel(x, y).unwrap();
        assert!((0.0..=FRAME_WIDTH as f64).contains(&u));
        assert!((0.0..=FRAME_HEIGHT as f64).contains(&v));
    }
    for p in [w.w_l, w.w_c, w.w_r] {
        let on = c
            .calibration
            .pixel_to_table(p.x as f64, p.y as f64)
            .unwrap();
        assert!(t.contains(on.x, on.y));
    }
}

fn check_config(text: &str) {
    match StackConfig::from_toml_str(text) {
        Ok(c) => check_accepted(&c),
        Err(ConfigError { key, .. }) => assert!(!key.is_empty()),
    }
}

/// The mutations edit what they mean to: scaling every number by 1 reads as the shipped file.
#[test]
fn scaling_by_one_changes_nothing() {
    let mut lines = DEFAULT_LINES.clone();
    for i in 0..lines.len() {
        for j in 0..8 {
            apply(&mut lines, &Mutation::ScaleNumber(i, j, 1.0));
        }
    }
    assert_eq!(
        StackConfig::from_toml_str(&lines.join("\n")),
        StackConfig::defaults()
    );
}

proptest! {
    #![proptest_config(config(SUITE_CASES))]

    #[test]
    fn config_files(text in config_text()) {
        check_config(&text);
    }
}

proptest! {
    #![proptest_config(config(MILLION))]

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn config_files_million(text in config_text()) {
        check_config(&text);
    }
}
