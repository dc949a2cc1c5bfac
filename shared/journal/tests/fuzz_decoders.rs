//! Fuzzing of the journal reader, `journal::read_from` (what `journal::read` runs on the file):
//! the file outlives the process that wrote it, may end in a line torn by a kill mid-write, and
//! may be damaged. Every input must give a typed error or the records it holds, never a panic:
//! a torn last line (cut at any byte, a character's middle included) is dropped, a bad line
//! elsewhere is `Corrupt` naming that line, and reading from memory is never an I/O error.
//! Inputs are journals of random records (Unicode text, extreme numbers) written as the writer
//! writes them, then torn or mutated (bytes flipped, lines dropped, duplicated, blank or CRLF),
//! and random bytes. The short runs are part of the suite; the `*_million` tests run 10^6 cases
//! each, in release:
//! `cargo test --release -p journal --test fuzz_decoders -- --ignored --test-threads 1`.

use std::path::Path;

use journal::*;
use proptest::prelude::*;
use test_support::fuzz::{MILLION, Mutation, apply, config, line_spans};

const SUITE_CASES: u32 = 600;

// ---------------------------------------------------------------------------------------------
// Records

fn text() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => "[ -~]{0,16}",
        1 => "\\PC{0,8}",
        1 => "[aé°µ✓\u{1F600}\"\\\\\n\t]{0,6}",
    ]
}

fn f32_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -700.0f32..700.0,
        1 => prop::num::f32::NORMAL | prop::num::f32::SUBNORMAL | prop::num::f32::ZERO,
    ]
}

fn f64_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1e4f64..1e4,
        1 => prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
    ]
}

fn pair() -> impl Strategy<Value = [f32; 2]> {
    prop::array::uniform2(f32_value())
}

fn perception() -> impl Strategy<Value = PerceptionRecord> {
    let refinement = (text(), pair(), pair(), f32_value()).prop_map(|(kind, coarse, offset, a)| {
        RefinementRecord {
            kind,
            coarse,
            offset,
            angle_deg: a,
        }
    });
    let contour =
        (any::<[bool; 4]>(), pair(), pair(), pair()).prop_map(|(b, c, l, r)| ContourRecord {
            found: b[0],
            centre: c,
            far_left: l,
            far_right: r,
            wedged_left: b[1],
            wedged_right: b[2],
            leaving_workspace: b[3],
        });
    let density =
        (text(), text(), f32_value(), any::<bool>()).prop_map(|(a, b, p, d)| DensityRecord {
            first: a,
            second: b,
            probability: p,
            first_denser: d,
        });
    let timings = prop::array::uniform6(f64_value()).prop_map(|t| TimingsRecord {
        hulk: t[0],
        loki: t[1],
        density: t[2],
        contour: t[3],
        total: t[4],
        round_trip: t[5],
    });
    (
        prop::array::uniform3(any::<u64>()),
        prop::collection::vec(prop::array::uniform3(f32_value()), 0..5),
        prop::collection::vec(refinement, 0..3),
        contour,
        prop::collection::vec(density, 0..3),
        f32_value(),
        timings,
        prop::collection::vec(text(), 0..3),
    )
        .prop_map(
            |(ids, keypoints, refinements, contour, density, score, t, ob)| PerceptionRecord {
                request_id: ids[0],
                frame_seq: ids[1],
                frame_capture_ns: ids[2],
                keypoints,
                refinements,
                contour,
                density,
                score,
                timings_ms: t,
                over_budget: ob,
            },
        )
}

fn outcome_kind() -> impl Strategy<Value = Option<OutcomeKind>> {
    prop::option::of(prop::sample::select(vec![
        OutcomeKind::Done,
        OutcomeKind::Fault,
        OutcomeKind::Lost,
        OutcomeKind::Rejected,
        OutcomeKind::RejectedArmFaulted,
        OutcomeKind::Timeout,
    ]))
}

fn state() -> impl Strategy<Value = StateRecord> {
    (
        any::<u32>(),
        prop::collection::vec(f32_value(), 0..6),
        text(),
        prop::array::uniform3(any::<u32>()),
    )
        .prop_map(|(t_prime, keyframe_scores, cursor, n)| StateRecord {
            t_prime,
            keyframe_scores,
            cursor,
            actions: n[0],
            node_deletions: n[1],
            recoveries: n[2],
        })
}

fn command() -> impl Strategy<Value = CommandRecord> {
    let arm = (
        text(),
        pair(),
        f32_value(),
        pair(),
        f32_value(),
        any::<bool>(),
        prop::array::uniform6(f64_value()),
    )
        .prop_map(
            |(side, grasp_px, angle_deg, move_px, rotate_deg, grasp, table)| ArmRecord {
                side,
                grasp_px,
                angle_deg,
                move_px,
                rotate_deg,
                grasp,
                table,
            },
        );
    (
        any::<u64>(),
        text(),
        any::<u64>(),
        any::<u64>(),
        prop::collection::vec(arm, 0..3),
    )
        .prop_map(
            |(command_id, primitive, based_on_frame_seq, issued_ns, arms)| CommandRecord {
                command_id,
                primitive,
                based_on_frame_seq,
                issued_ns,
                arms,
            },
        )
}

fn record() -> impl Strategy<Value = Record> {
    let start =
        (any::<u64>(), text(), text(), f64_value()).prop_map(|(e, p, s, t)| Record::Start {
            episode_id: e,
            policy: p,
            scenario: s,
            started_unix_s: t,
        });
    let sent = (
        any::<u32>(),
        text(),
        perception(),
        command(),
        prop::option::of(text()),
        state(),
    )
        .prop_map(
            |(step, reason, perception, command, frame_png, after)| Record::Sent {
                step,
                reason,
                perception,
                command,
                frame_png,
                after,
            },
        );
    let outcome = (
        any::<u32>(),
        any::<u64>(),
        text(),
        outcome_kind(),
        f64_value(),
        prop::option::of(state()),
        prop::option::of(f64_value()),
    )
        .prop_map(
            |(step, command_id, outcome, outcome_kind, arm_s, state, decision_ms)| {
                Record::Outcome {
                    step,
                    command_id,
                    outcome,
                    outcome_kind,
                    arm_s,
                    state,
                    decision_ms,
                }
            },
        );
    let end = (
        text(),
        prop::array::uniform3(any::<u32>()),
        prop::option::of(text()),
        prop::option::of(text()),
    )
        .prop_map(|(reason, n, ground_truth, frame_png)| Record::End {
            end_kind: [
                EndKind::Untangled,
                EndKind::NoProgress,
                EndKind::ActionCap,
                EndKind::OutOfReach,
                EndKind::NoArmOutcome,
                EndKind::NeedsOperator,
                EndKind::PerceptionFailed,
                EndKind::NoCableInView,
            ]
            .get(n[0] as usize % 9)
            .copied(),
            reason,
            actions: n[0],
            node_deletions: n[1],
            recoveries: n[2],
            ground_truth,
            frame_png,
        });
    let recovery_sent = (any::<u64>(), any::<u64>(), text(), any::<u32>()).prop_map(
        |(command_id, issued_ns, primitive, attempt)| Record::RecoverySent {
            command_id,
            issued_ns,
            primitive,
            attempt,
        },
    );
    let recovery_outcome =
        (any::<u64>(), text(), outcome_kind()).prop_map(|(command_id, outcome, outcome_kind)| {
            Record::RecoveryOutcome {
                command_id,
                outcome,
                outcome_kind,
            }
        });
    prop_oneof![1 => start, 3 => sent, 3 => outcome, 1 => recovery_sent, 1 => recovery_outcome, 1 => end]
}

/// The lines the writer writes: one JSON object each.
fn written(records: &[Record]) -> Vec<u8> {
    let mut out = Vec::new();
    for r in records {
        out.extend(serde_json::to_string(r).unwrap().bytes());
        out.push(b'\n');
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Journals, torn and mutated

/// Records, and the journal with its last line cut at `cut` bytes (a kill mid-write: the
/// newline is never written; `cut` past the line's end keeps it whole).
fn torn_journal() -> impl Strategy<Value = (Vec<Record>, Vec<u8>)> {
    (prop::collection::vec(record(), 1..6), any::<usize>()).prop_map(|(records, cut)| {
        let mut bytes = written(&records[..records.len() - 1]);
        let last = serde_json::to_string(&records[records.len() - 1]).unwrap();
        // Half the cuts in the line's last few bytes, where a tear leaves the most behind.
        let len = last.len();
        let cut = if cut % 2 == 0 {
            cut % (len + 2)
        } else {
            len.saturating_sub(cut % 8)
        };
        bytes.extend(&last.as_bytes()[..cut.min(len)]);
        if cut > len {
            bytes.push(b'\n');
        }
        (records, bytes)
    })
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let insert = prop_oneof![
        Just(b"\n".to_vec()),
        Just(b"\n\n".to_vec()),
        Just(b"   \n".to_vec()),
        Just(b"\r".to_vec()),
        Just(vec![0xff]),
        Just(vec![0xc3]),
        Just(b"\xe2\x9c".to_vec()),
        Just(b"{}".to_vec()),
        Just(b"null".to_vec()),
        Just(b"1e999".to_vec()),
        Just(b"\"kind\":\"end\",".to_vec()),
        prop::collection::vec(any::<u8>(), 1..8),
    ];
    prop_oneof![
        3 => (any::<usize>(), 0u8..8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::SetByte(i, b)),
        1 => (any::<usize>(), 1usize..24).prop_map(|(i, n)| Mutation::Delete(i, n)),
        2 => (any::<usize>(), insert).prop_map(|(i, b)| Mutation::Insert(i, b)),
        1 => any::<usize>().prop_map(Mutation::Truncate),
        1 => any::<usize>().prop_map(Mutation::DropLine),
        1 => any::<usize>().prop_map(Mutation::DuplicateLine),
        1 => any::<usize>().prop_map(Mutation::CrLf),
    ]
}

fn journal_bytes() -> impl Strategy<Value = Vec<u8>> {
    let mutated = (
        prop::collection::vec(record(), 0..6),
        prop::collection::vec(mutation(), 1..4),
    )
        .prop_map(|(records, ms)| {
            let mut bytes = written(&records);
            for m in &ms {
                apply(&mut bytes, m);
            }
            bytes
        });
    prop_oneof![
        6 => mutated,
        2 => torn_journal().prop_map(|(_, b)| b),
        1 => prop::collection::vec(any::<u8>(), 0..400),
        1 => "[ -~\n]{0,200}".prop_map(String::into_bytes),
    ]
}

// ---------------------------------------------------------------------------------------------
// Properties

const PATH: &str = "fuzz/journal.jsonl";

/// A torn last line is dropped and nothing else: the records before it read back whole. A
/// last line written whole but for its newline is a record like any other.
fn check_torn(records: &[Record], bytes: &[u8]) {
    let read = read_from(bytes, Path::new(PATH)).expect("a torn last line must be dropped");
    let last = serde_json::to_string(&records[records.len() - 1]).unwrap();
    let whole = bytes
        .strip_suffix(b"\n")
        .unwrap_or(bytes)
        .ends_with(last.as_bytes());
    let want = if whole {
        records
    } else {
        &records[..records.len() - 1]
    };
    assert_eq!(read, want);
}

/// Any bytes: the records, or `Corrupt` naming a line before the last, never `Io` from memory.
fn check_any(bytes: &[u8]) {
    // What `BufRead::lines` counts as lines: a final newline ends the last one.
    let lines = line_spans(bytes).len();
    match read_from(bytes, Path::new(PATH)) {
        Ok(records) => assert!(records.len() <= lines),
        Err(JournalError::Corrupt { line, path, .. }) => {
            assert!(line >= 1 && line < lines, "line {line} of {lines}");
            assert_eq!(path, Path::new(PATH));
        }
        Err(e @ JournalError::Io { .. }) => panic!("reading from memory failed: {e}"),
    }
}

/// The planner resumes from a journal the writer wrote: what was written reads back exactly.
fn check_round_trip(records: &[Record]) {
    let bytes = written(records);
    assert_eq!(read_from(&bytes[..], Path::new(PATH)).unwrap(), records);
}

// ---------------------------------------------------------------------------------------------
// The runs

proptest! {
    #![proptest_config(config(SUITE_CASES))]

    #[test]
    fn torn_journals((records, bytes) in torn_journal()) {
        check_torn(&records, &bytes);
    }

    #[test]
    fn damaged_journals(bytes in journal_bytes()) {
        check_any(&bytes);
    }

    #[test]
    fn journals_round_trip(records in prop::collection::vec(record(), 0..6)) {
        check_round_trip(&records);
    }
}

proptest! {
    #![proptest_config(config(MILLION))]

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn torn_journals_million((records, bytes) in torn_journal()) {
        check_torn(&records, &bytes);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn damaged_journals_million(bytes in journal_bytes()) {
        check_any(&bytes);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn journals_round_trip_million(records in prop::collection::vec(record(), 0..6)) {
        check_round_trip(&records);
    }
}
