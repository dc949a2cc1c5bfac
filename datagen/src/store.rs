//! Kept cable states: the data that is costly to make. A knot and its oracle episode take
//! seconds to minutes of physics; rendering one of its states takes milliseconds. So the states
//! are kept, in the repository (`data/states/`), and every run of `datagen` adds to them: the
//! training renders its frames from all of them, and no run simulates a seed that is kept.
//!
//! The store is a folder:
//! - `t{tier}/s{seed}-m{moves}{a}.bin.zst`: one episode (the knot as generated and the states
//!   after each of up to `moves` oracle Node Deletions, with the approach frames where `a`),
//!   zstd-compressed, in the binary layout of [`encode`]. An episode without states (a knot that
//!   cannot be tied) is kept too, so that it is not tried again.
//! - `manifest.json` ([`Manifest`]): the stamp, the counts (`train_states`, the held-out ones,
//!   a table of states by tier and crossing count) and what each run added, at what rate.
//!
//! Every file carries the stamp it was made under ([`stamp`]: the physics, the knot generator,
//! the jaws and the stack's configuration). A store or a file stamped otherwise is refused
//! whole, never mixed in: states of other physics are other data.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sim::cable::CableParams;
use sim::grasp::JawParams;
use stack_config::StackConfig;

use crate::episodes::{CableSample, Phase, Source, ToolView};
use crate::preset::{is_held_out, is_selection};

/// What a kept file starts with (before compression), then its format version.
const MAGIC: &[u8; 8] = b"CSTATES\0";
const FORMAT: u32 = 1;
/// zstd's level: the files are small and written once, read many times.
const LEVEL: i32 = 12;
/// Largest file the store writes or reads, bytes (the repository's limit is 20 MB).
pub const MAX_FILE_BYTES: usize = 16 << 20;
/// The manifest's name in the store.
pub const MANIFEST: &str = "manifest.json";

/// Why the store refused or failed.
#[derive(Debug, Clone, PartialEq)]
pub enum StoreError {
    /// Reading or writing a file failed.
    Io { path: String, error: String },
    /// The store or one of its files was made under another stamp (physics, generator,
    /// configuration): its states are not this generator's and are not used.
    OtherStamp {
        path: String,
        found: String,
        expected: String,
    },
    /// Not a kept-states file, or one cut short or corrupted.
    Malformed { path: String, why: String },
}

impl std::fmt::Display for StoreError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StoreError::Io { path, error } => write!(f, "{path}: {error}"),
            StoreError::OtherStamp {
                path,
                found,
                expected,
            } => write!(
                f,
                "{path}: kept states made under another stamp ({found:?}; this generator's is \
                 {expected:?}): they are refused, not mixed in. Keep them under another folder \
                 (--states) or move this one aside to simulate afresh"
            ),
            StoreError::Malformed { path, why } => {
                write!(f, "{path}: not a kept-states file: {why}")
            }
        }
    }
}

impl std::error::Error for StoreError {}

fn io_error(path: &Path, e: std::io::Error) -> StoreError {
    StoreError::Io {
        path: path.display().to_string(),
        error: e.to_string(),
    }
}

/// FNV-1a of a value's Debug form (it lists every field): a stable digest without a dependency.
fn digest(value: &impl std::fmt::Debug) -> u64 {
    format!("{value:?}")
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
}

/// The digest a DAgger round's episodes are kept under ([`EpisodeKey::policy`]): of the bytes of
/// the model files that drove the learned policy, in order. Other models visit other states
/// and make other episodes; a rerun with the same models finds its episodes kept.
pub fn models_digest(files: &[&[u8]]) -> u32 {
    let h = files.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, f| {
        // Each file's length first: the same bytes split otherwise are other models.
        (f.len() as u64)
            .to_le_bytes()
            .iter()
            .chain(f.iter())
            .fold(h, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3))
    });
    (h ^ (h >> 32)) as u32
}

/// What the states depend on besides their episode's tier, seed and plan: the physics
/// ([`sim::PHYSICS_VERSION`]), the knot generator and the cable it settles
/// ([`sim::knot_fixture::generator_stamp`]), the jaws, and the stack's configuration as far as
/// it can move the simulated cable ([`states_config`]).
pub fn stamp(config: &StackConfig) -> String {
    format!(
        "physics {} knots {} jaws {:016x} config {:016x}",
        sim::PHYSICS_VERSION,
        sim::knot_fixture::generator_stamp(&CableParams::default()),
        digest(&JawParams::default()),
        digest(&states_config(config))
    )
}

/// The part of the configuration a kept state depends on: every table but those that cannot
/// move the simulated cable (the run's mode, the IPC names, the recorder), and without the
/// paths (the models' folder: a DAgger round is keyed by the models' bytes, not by where they
/// lie; the journal's). The whole configuration was stamped before, and a planner key added at
/// a default that changed nothing refused every kept state (`--restamp-from` took them over).
/// A key added to one of these tables changes the stamp too: check that its default leaves the
/// states as they were, then restamp the store.
fn states_config(config: &StackConfig) -> impl std::fmt::Debug + '_ {
    let mut perception = config.perception.clone();
    perception.models_dir.clear();
    let mut planner = config.planner.clone();
    planner.journal_dir.clear();
    (
        &config.camera,
        perception,
        planner,
        &config.arm,
        &config.sim_robot,
        &config.world,
        &config.workspace,
        &config.calibration_points,
        &config.calibration,
    )
}

/// One kept episode: its knot and its plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct EpisodeKey {
    pub tier: u32,
    pub seed: u64,
    /// Oracle Node Deletions after the generated knot, at most.
    pub moves: u32,
    /// Whether each move adds frames of its approach, the tools in view.
    pub approach_frames: bool,
    /// The learned policy's episode of a DAgger round, driven by the models of this digest
    /// (`models_digest`; `moves` 0, no approach frames): the states it looked at, which the
    /// oracle labels when they are rendered. None: the oracle's own episode.
    pub policy: Option<u32>,
}

impl EpisodeKey {
    fn file_name(&self) -> String {
        match self.policy {
            Some(models) => format!("s{:05}-p{models:08x}.bin.zst", self.seed),
            None => format!(
                "s{:05}-m{}{}.bin.zst",
                self.seed,
                self.moves,
                if self.approach_frames { "a" } else { "" }
            ),
        }
    }

    /// The DAgger round's episode of `tier` and `seed`, driven by the models of `models`.
    pub fn policy(tier: u32, seed: u64, models: u32) -> EpisodeKey {
        EpisodeKey {
            tier,
            seed,
            moves: 0,
            approach_frames: false,
            policy: Some(models),
        }
    }

    /// The key a store path names, if it names one.
    fn of_path(rel: &Path) -> Option<EpisodeKey> {
        let mut parts = rel.iter();
        let tier = parts.next()?.to_str()?.strip_prefix('t')?.parse().ok()?;
        let name = parts.next()?.to_str()?.strip_suffix(".bin.zst")?;
        if parts.next().is_some() {
            return None;
        }
        let (seed, plan) = name.strip_prefix('s')?.split_once('-')?;
        if let Some(models) = plan.strip_prefix('p') {
            if models.len() != 8 {
                return None;
            }
            return Some(EpisodeKey::policy(
                tier,
                seed.parse().ok()?,
                u32::from_str_radix(models, 16).ok()?,
            ));
        }
        let plan = plan.strip_prefix('m')?;
        let (moves, approach_frames) = match plan.strip_suffix('a') {
            Some(m) => (m, true),
            None => (plan, false),
        };
        Some(EpisodeKey {
            tier,
            seed: seed.parse().ok()?,
            moves: moves.parse().ok()?,
            approach_frames,
            policy: None,
        })
    }
}

/// What one run of `datagen` added to the store, and how fast.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// When the run started, nanoseconds since the Unix epoch: the run's identity, so the record
    /// it rewrites as it goes replaces its own earlier one.
    pub started_unix_ns: u64,
    /// Whether the run had finished when this record was written (a run stopped early keeps
    /// what it had finished, and its record says so).
    pub finished: bool,
    /// The seeds the run was asked for, first and last.
    pub seeds: [u64; 2],
    /// Episodes it simulated (the kept ones it skipped are not counted).
    pub episodes: usize,
    /// States those episodes gave.
    pub states: usize,
    pub seconds: f64,
    pub threads: usize,
    pub states_per_minute: f64,
    /// The machine's CPU, as `/proc/cpuinfo` names it.
    pub cpu: String,
    /// The learned policy whose episodes the run kept (a DAgger round, `dagger --states`);
    /// None: the oracle's (`datagen`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<String>,
}

impl RunRecord {
    /// The record of a run that started at `started_unix_ns` (its identity) and has run since
    /// `started`, with what it has finished so far.
    pub fn measured(
        started_unix_ns: u64,
        started: std::time::Instant,
        seeds: [u64; 2],
        (episodes, states): (usize, usize),
        threads: usize,
        finished: bool,
    ) -> RunRecord {
        let seconds = started.elapsed().as_secs_f64();
        RunRecord {
            started_unix_ns,
            finished,
            seeds,
            episodes,
            states,
            seconds: (seconds * 10.0).round() / 10.0,
            threads,
            states_per_minute: (states as f64 / (seconds / 60.0).max(1e-9) * 10.0).round() / 10.0,
            cpu: platform::sched::cpu_model().unwrap_or_else(|| "unknown".into()),
            policy: None,
        }
    }
}

/// Nanoseconds since the Unix epoch now: a run's identity in the manifest.
pub fn unix_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The store's summary, rebuilt from its files whenever a run adds to them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub stamp: String,
    /// Distinct states of training seeds (neither held out nor selection seeds), every plan.
    pub train_states: usize,
    /// States of held-out seeds ([`is_held_out`]): evaluated on, never trained on.
    pub heldout_states: usize,
    /// States of the selection seeds ([`is_selection`]): the trainers choose their epoch on
    /// them; neither trained on nor a held-out figure. (Absent from manifests before them.)
    #[serde(default)]
    pub select_states: usize,
    /// Of all states: taken while a primitive's jaws approached the cable (tools in view).
    pub approach_states: usize,
    /// Of all states: visited by the learned policy (DAgger).
    pub policy_states: usize,
    pub episodes: usize,
    /// Episodes kept without states: knots the generator cannot tie, `[tier, seed]`.
    pub untieable: Vec<[u64; 2]>,
    /// Training seeds kept, first and last, and how many.
    pub train_seeds: TrainSeeds,
    /// Training states by tier (`"t1"`...) and crossing count: entry k counts the states with
    /// k crossings, the last those with [`CROSSINGS_CAP`] or more.
    pub train_by_tier_and_crossings: BTreeMap<String, [usize; CROSSINGS_CAP + 1]>,
    /// Every run that added to the store, oldest first.
    pub runs: Vec<RunRecord>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainSeeds {
    pub first: u64,
    pub last: u64,
    pub count: usize,
}

/// Crossing counts from this one up share the last column of the manifest's table.
pub const CROSSINGS_CAP: usize = 12;

/// A folder of kept states under one stamp.
#[derive(Debug, Clone)]
pub struct StateStore {
    dir: PathBuf,
    stamp: String,
}

impl StateStore {
    /// Opens (or makes) the store in `dir` for states made under `stamp`. A store whose
    /// manifest says another stamp is refused.
    pub fn open(dir: &Path, stamp: &str) -> Result<StateStore, StoreError> {
        fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
        let store = StateStore {
            dir: dir.to_path_buf(),
            stamp: stamp.to_string(),
        };
        if let Some(m) = store.manifest()?
            && m.stamp != stamp
        {
            return Err(StoreError::OtherStamp {
                path: dir.join(MANIFEST).display().to_string(),
                found: m.stamp,
                expected: stamp.to_string(),
            });
        }
        Ok(store)
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, key: &EpisodeKey) -> PathBuf {
        self.dir
            .join(format!("t{}", key.tier))
            .join(key.file_name())
    }

    pub fn has(&self, key: &EpisodeKey) -> bool {
        self.path(key).is_file()
    }

    /// The kept states of `key`'s episode, or None when it is not kept.
    pub fn read(&self, key: &EpisodeKey) -> Result<Option<Vec<CableSample>>, StoreError> {
        let path = self.path(key);
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_error(&path, e)),
        };
        let states = decode_file(&bytes, &self.stamp, &path)?;
        // A file renamed or copied under another episode's name is not that episode.
        if let Some(s) = states
            .iter()
            .find(|s| s.tier != key.tier || s.seed != key.seed)
        {
            return Err(StoreError::Malformed {
                path: path.display().to_string(),
                why: format!(
                    "holds a state of tier {} seed {}, not tier {} seed {}",
                    s.tier, s.seed, key.tier, key.seed
                ),
            });
        }
        Ok(Some(states))
    }

    /// Keeps `states` as `key`'s episode, whole or not at all: a temporary file renamed into
    /// place, so a killed run never leaves half an episode that a later run takes as kept.
    pub fn write(&self, key: &EpisodeKey, states: &[CableSample]) -> Result<(), StoreError> {
        let path = self.path(key);
        let bytes = encode_file(states, &self.stamp, &path)?;
        let parent = path.parent().expect("a store path has a tier folder");
        fs::create_dir_all(parent).map_err(|e| io_error(parent, e))?;
        let tmp = path.with_extension("part");
        let mut f = fs::File::create(&tmp).map_err(|e| io_error(&tmp, e))?;
        f.write_all(&bytes)
            .and_then(|_| f.sync_data())
            .map_err(|e| io_error(&tmp, e))?;
        fs::rename(&tmp, &path).map_err(|e| io_error(&path, e))
    }

    /// Every kept episode, in key order.
    pub fn episodes(&self) -> Result<Vec<EpisodeKey>, StoreError> {
        let mut keys = Vec::new();
        for tier_dir in read_dir(&self.dir)? {
            if !tier_dir.is_dir() {
                continue;
            }
            for f in read_dir(&tier_dir)? {
                let rel = f.strip_prefix(&self.dir).unwrap_or(&f);
                if let Some(key) = EpisodeKey::of_path(rel) {
                    keys.push(key);
                }
            }
        }
        keys.sort();
        Ok(keys)
    }

    /// The manifest as last written, if there is one.
    pub fn manifest(&self) -> Result<Option<Manifest>, StoreError> {
        let path = self.dir.join(MANIFEST);
        let text = match fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_error(&path, e)),
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| StoreError::Malformed {
                path: path.display().to_string(),
                why: e.to_string(),
            })
    }

    /// Rebuilds the manifest from the kept files (they are the truth; the manifest sums them
    /// up), adding `run` to the runs kept before, or replacing that run's earlier record.
    pub fn write_manifest(&self, run: Option<RunRecord>) -> Result<Manifest, StoreError> {
        let mut runs = self.manifest()?.map(|m| m.runs).unwrap_or_default();
        if let Some(run) = run {
            runs.retain(|r| r.started_unix_ns != run.started_unix_ns);
            runs.push(run);
        }
        let mut m = Manifest {
            format: FORMAT,
            stamp: self.stamp.clone(),
            train_states: 0,
            heldout_states: 0,
            select_states: 0,
            approach_states: 0,
            policy_states: 0,
            episodes: 0,
            untieable: Vec::new(),
            train_seeds: TrainSeeds::default(),
            train_by_tier_and_crossings: BTreeMap::new(),
            runs,
        };
        let mut seeds = std::collections::BTreeSet::new();
        for key in self.episodes()? {
            let states = self.read(&key)?.unwrap_or_default();
            m.episodes += 1;
            if states.is_empty() {
                m.untieable.push([u64::from(key.tier), key.seed]);
            }
            for s in &states {
                m.approach_states += usize::from(s.phase == Phase::Approach);
                m.policy_states += usize::from(s.source == Source::Policy);
            }
            if is_held_out(key.seed) {
                m.heldout_states += states.len();
                continue;
            }
            if is_selection(key.seed) {
                m.select_states += states.len();
                continue;
            }
            seeds.insert(key.seed);
            m.train_states += states.len();
            let row = m
                .train_by_tier_and_crossings
                .entry(format!("t{}", key.tier))
                .or_default();
            for s in &states {
                row[s.crossings.min(CROSSINGS_CAP)] += 1;
            }
        }
        m.train_seeds = TrainSeeds {
            first: seeds.first().copied().unwrap_or(0),
            last: seeds.last().copied().unwrap_or(0),
            count: seeds.len(),
        };
        let path = self.dir.join(MANIFEST);
        let text = serde_json::to_string_pretty(&m).expect("a manifest serialises") + "\n";
        let tmp = path.with_extension("json.part");
        fs::write(&tmp, text).map_err(|e| io_error(&tmp, e))?;
        fs::rename(&tmp, &path).map_err(|e| io_error(&path, e))?;
        Ok(m)
    }
}

/// Takes the store in `dir`, made under stamp `from`, as made under `to`: every file rewritten
/// with the same states under the new stamp, then the manifest. For a change that was checked
/// to leave every kept state as it was (the stamp's definition, or a key added at a default that
/// reproduces the old behaviour); a file of any third stamp is refused. A run that was stopped
/// resumes: files already under `to` are left as they are. Returns how many files it rewrote.
pub fn restamp(dir: &Path, from: &str, to: &str) -> Result<usize, StoreError> {
    let old = StateStore {
        dir: dir.to_path_buf(),
        stamp: from.to_string(),
    };
    let new = StateStore {
        dir: dir.to_path_buf(),
        stamp: to.to_string(),
    };
    match old.manifest()? {
        Some(m) if m.stamp == from || m.stamp == to => {}
        Some(m) => {
            return Err(StoreError::OtherStamp {
                path: dir.join(MANIFEST).display().to_string(),
                found: m.stamp,
                expected: from.to_string(),
            });
        }
        None => {
            return Err(StoreError::Malformed {
                path: dir.join(MANIFEST).display().to_string(),
                why: "no manifest: not a store of kept states".into(),
            });
        }
    }
    let mut rewritten = 0;
    for key in new.episodes()? {
        match new.read(&key) {
            Ok(_) => continue,
            Err(StoreError::OtherStamp { .. }) => {}
            Err(e) => return Err(e),
        }
        let states = old.read(&key)?.unwrap_or_default();
        new.write(&key, &states)?;
        rewritten += 1;
    }
    new.write_manifest(None)?;
    Ok(rewritten)
}

fn read_dir(dir: &Path) -> Result<Vec<PathBuf>, StoreError> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(|e| io_error(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    v.sort();
    Ok(v)
}

/// The file of `states` made under `stamp`: [`encode`] compressed.
fn encode_file(states: &[CableSample], stamp: &str, path: &Path) -> Result<Vec<u8>, StoreError> {
    let raw = encode(states, stamp);
    let bytes = zstd::bulk::compress(&raw, LEVEL).map_err(|e| io_error(path, e))?;
    if bytes.len() > MAX_FILE_BYTES {
        return Err(StoreError::Malformed {
            path: path.display().to_string(),
            why: format!("{} bytes, over the store's {MAX_FILE_BYTES}", bytes.len()),
        });
    }
    Ok(bytes)
}

fn decode_file(bytes: &[u8], stamp: &str, path: &Path) -> Result<Vec<CableSample>, StoreError> {
    let malformed = |why: String| StoreError::Malformed {
        path: path.display().to_string(),
        why,
    };
    let raw = zstd::bulk::decompress(bytes, 4 * MAX_FILE_BYTES)
        .map_err(|e| malformed(format!("zstd: {e}")))?;
    let (found, states) = decode(&raw).map_err(malformed)?;
    if found != stamp {
        return Err(StoreError::OtherStamp {
            path: path.display().to_string(),
            found,
            expected: stamp.to_string(),
        });
    }
    Ok(states)
}

/// The uncompressed layout, little-endian: `MAGIC`, format (u32), the stamp (u32 length, UTF-8),
/// the number of states (u32), then each state: tier (u32), seed (u64), step (u32), source (u8:
/// 0 oracle, 1 policy), phase (u8: 0 rest, 1 approach), crossings (u32), radius (f64), spheres
/// (u32) and their centres (3 f64 each), then per tool a flag (u8) and, where 1, its tip,
/// approach and closing axes (3 f64 each) and jaw angle (f64). Doubles, so a kept state is the
/// simulated one exactly, and renders to the same frame.
pub fn encode(states: &[CableSample], stamp: &str) -> Vec<u8> {
    let mut b = Vec::with_capacity(64 + states.len() * 1600);
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&FORMAT.to_le_bytes());
    b.extend_from_slice(&(stamp.len() as u32).to_le_bytes());
    b.extend_from_slice(stamp.as_bytes());
    b.extend_from_slice(&(states.len() as u32).to_le_bytes());
    let f = |b: &mut Vec<u8>, v: f64| b.extend_from_slice(&v.to_le_bytes());
    for s in states {
        b.extend_from_slice(&s.tier.to_le_bytes());
        b.extend_from_slice(&s.seed.to_le_bytes());
        b.extend_from_slice(&s.step.to_le_bytes());
        b.push(match s.source {
            Source::Oracle => 0,
            Source::Policy => 1,
        });
        b.push(match s.phase {
            Phase::Rest => 0,
            Phase::Approach => 1,
        });
        b.extend_from_slice(&(s.crossings as u32).to_le_bytes());
        f(&mut b, s.radius);
        b.extend_from_slice(&(s.points.len() as u32).to_le_bytes());
        for p in &s.points {
            p.iter().for_each(|&v| f(&mut b, v));
        }
        for t in &s.tools {
            match t {
                None => b.push(0),
                Some(t) => {
                    b.push(1);
                    for v in [t.tip, t.approach, t.closing] {
                        v.iter().for_each(|&x| f(&mut b, x));
                    }
                    f(&mut b, t.jaw_angle_rad);
                }
            }
        }
    }
    b
}

/// Reads [`encode`]'s layout: the stamp and the states, or why not.
pub fn decode(raw: &[u8]) -> Result<(String, Vec<CableSample>), String> {
    let mut r = Reader { raw, at: 0 };
    if r.take(MAGIC.len())? != MAGIC {
        return Err("no kept-states header".into());
    }
    let format = r.u32()?;
    if format != FORMAT {
        return Err(format!("format {format}, this reader knows {FORMAT}"));
    }
    let n = r.u32()? as usize;
    let stamp = String::from_utf8(r.take(n)?.to_vec()).map_err(|_| "the stamp is not UTF-8")?;
    let count = r.u32()? as usize;
    let mut states = Vec::with_capacity(count.min(1 << 16));
    for i in 0..count {
        let s = r.state().map_err(|e| format!("state {i}: {e}"))?;
        states.push(s);
    }
    if r.at != raw.len() {
        return Err(format!("{} bytes after the last state", raw.len() - r.at));
    }
    Ok((stamp, states))
}

struct Reader<'a> {
    raw: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.raw.len());
        let end = end.ok_or_else(|| format!("cut short at byte {}", self.at))?;
        let s = &self.raw[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn f64(&mut self) -> Result<f64, String> {
        let v = f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes"));
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!(
                "a value that is not finite before byte {}",
                self.at
            ))
        }
    }
    fn point(&mut self) -> Result<[f64; 3], String> {
        Ok([self.f64()?, self.f64()?, self.f64()?])
    }
    fn state(&mut self) -> Result<CableSample, String> {
        let tier = self.u32()?;
        let seed = self.u64()?;
        let step = self.u32()?;
        let source = match self.u8()? {
            0 => Source::Oracle,
            1 => Source::Policy,
            k => return Err(format!("source {k}")),
        };
        let phase = match self.u8()? {
            0 => Phase::Rest,
            1 => Phase::Approach,
            k => return Err(format!("phase {k}")),
        };
        let crossings = self.u32()? as usize;
        let radius = self.f64()?;
        if radius <= 0.0 {
            return Err(format!("cable radius {radius}"));
        }
        let n = self.u32()? as usize;
        if !(2..=sim::MAX_NODES).contains(&n) {
            return Err(format!("{n} spheres (2 to {} allowed)", sim::MAX_NODES));
        }
        let points = (0..n)
            .map(|_| self.point())
            .collect::<Result<Vec<_>, _>>()?;
        let mut tools = [None, None];
        for t in &mut tools {
            *t = match self.u8()? {
                0 => None,
                1 => Some(ToolView {
                    tip: self.point()?,
                    approach: self.point()?,
                    closing: self.point()?,
                    jaw_angle_rad: self.f64()?,
                }),
                k => return Err(format!("tool flag {k}")),
            };
        }
        Ok(CableSample {
            tier,
            seed,
            step,
            source,
            phase,
            points,
            radius,
            crossings,
            tools,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(seed: u64, phase: Phase) -> CableSample {
        let mut s = CableSample::at_rest(
            2,
            seed,
            1,
            Source::Oracle,
            vec![
                [0.0, 0.0, 0.0025],
                [0.0045, 0.001, 0.0025],
                [0.009, 0.0, 0.0031],
            ],
        );
        s.phase = phase;
        if phase == Phase::Approach {
            s.tools[1] = Some(ToolView {
                tip: [0.01, 0.0, 0.02],
                approach: [0.0, 0.0, -1.0],
                closing: [1.0, 0.0, 0.0],
                jaw_angle_rad: 0.7,
            });
        }
        s
    }

    fn store(name: &str, stamp: &str) -> (test_support::TempDir, StateStore) {
        let guard = test_support::temp_dir(&format!("datagen_store_{name}"));
        let s = StateStore::open(&guard.path().join("states"), stamp).unwrap();
        (guard, s)
    }

    #[test]
    fn kept_states_come_back_exactly_and_a_bad_file_says_why() {
        let states = vec![sample(7, Phase::Rest), sample(7, Phase::Approach)];
        let raw = encode(&states, "s1");
        assert_eq!(decode(&raw).unwrap(), ("s1".to_string(), states.clone()));
        // Cut short, trailing bytes, a NaN, a wrong header: each refused with its reason.
        assert!(
            decode(&raw[..raw.len() - 3])
                .unwrap_err()
                .contains("cut short")
        );
        let mut long = raw.clone();
        long.push(0);
        assert!(decode(&long).unwrap_err().contains("after the last state"));
        let mut nan = raw.clone();
        let at = raw.len() - 8; // the last tool's jaw angle
        nan[at..].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(decode(&nan).unwrap_err().contains("not finite"));
        assert!(decode(b"not a states file").unwrap_err().contains("header"));
    }

    #[test]
    fn an_episode_is_kept_once_and_the_manifest_counts_train_held_out_and_selection_apart() {
        let (_g, s) = store("manifest", "stamp A");
        let key = |tier, seed| EpisodeKey {
            tier,
            seed,
            moves: 4,
            approach_frames: true,
            policy: None,
        };
        assert_eq!(s.read(&key(2, 7)).unwrap(), None);
        let states = vec![sample(7, Phase::Rest), sample(7, Phase::Approach)];
        s.write(&key(2, 7), &states).unwrap();
        s.write(&key(3, 9), &[]).unwrap();
        s.write(&key(2, 1001), &[sample(1001, Phase::Rest)])
            .unwrap();
        s.write(&key(2, 903), &vec![sample(903, Phase::Rest); 3])
            .unwrap();
        assert!(s.has(&key(2, 7)) && !s.has(&key(1, 7)));
        // A file copied under another episode's name is refused, not taken for that episode.
        fs::create_dir_all(s.dir().join("t4")).unwrap();
        fs::copy(s.path(&key(2, 7)), s.path(&key(4, 7))).unwrap();
        assert!(matches!(
            s.read(&key(4, 7)),
            Err(StoreError::Malformed { .. })
        ));
        fs::remove_file(s.path(&key(4, 7))).unwrap();
        assert_eq!(s.read(&key(2, 7)).unwrap(), Some(states));
        assert_eq!(
            s.episodes().unwrap(),
            vec![key(2, 7), key(2, 903), key(2, 1001), key(3, 9)]
        );
        let run = RunRecord {
            started_unix_ns: 100,
            finished: true,
            seeds: [7, 9],
            episodes: 2,
            states: 2,
            seconds: 60.0,
            threads: 2,
            states_per_minute: 2.0,
            cpu: "test".into(),
            policy: None,
        };
        let m = s.write_manifest(Some(run.clone())).unwrap();
        assert_eq!(
            (m.train_states, m.heldout_states, m.select_states),
            (2, 1, 3)
        );
        assert_eq!((m.approach_states, m.episodes), (1, 4));
        assert_eq!(m.untieable, vec![[3, 9]]);
        assert_eq!(
            m.train_seeds,
            TrainSeeds {
                first: 7,
                last: 9,
                count: 2
            }
        );
        let crossings = sample(7, Phase::Rest).crossings;
        assert_eq!(m.train_by_tier_and_crossings["t2"][crossings], 2);
        assert_eq!(m.train_by_tier_and_crossings["t2"].iter().sum::<usize>(), 2);
        // A run rewrites its own record as it goes; a later run keeps the earlier ones'.
        let later = RunRecord {
            started_unix_ns: 200,
            ..run.clone()
        };
        s.write_manifest(Some(later.clone())).unwrap();
        let again = s.write_manifest(Some(later.clone())).unwrap();
        assert_eq!(again.runs, vec![run, later]);
        assert_eq!(s.manifest().unwrap(), Some(again));
    }

    #[test]
    fn a_dagger_episode_is_kept_beside_the_oracles_and_counts_as_the_policys_training_states() {
        let (_g, s) = store("dagger", "stamp A");
        let oracle = EpisodeKey {
            tier: 2,
            seed: 7,
            moves: 4,
            approach_frames: true,
            policy: None,
        };
        s.write(&oracle, &[sample(7, Phase::Rest)]).unwrap();
        let mut visited = sample(7, Phase::Rest);
        visited.source = Source::Policy;
        let (round, other_models) = (EpisodeKey::policy(2, 7, 1), EpisodeKey::policy(2, 7, 2));
        s.write(&round, &[visited.clone(), visited.clone()])
            .unwrap();
        assert!(s.has(&round) && !s.has(&other_models));
        assert_eq!(s.episodes().unwrap(), vec![round, oracle]);
        let m = s.write_manifest(None).unwrap();
        assert_eq!((m.train_states, m.policy_states, m.episodes), (3, 2, 2));
    }

    #[test]
    fn states_of_another_stamp_are_refused_not_mixed_in() {
        let (guard, s) = store("stamp", "physics 1");
        let key = EpisodeKey {
            tier: 2,
            seed: 3,
            moves: 4,
            approach_frames: true,
            policy: None,
        };
        s.write(&key, &[sample(3, Phase::Rest)]).unwrap();
        s.write_manifest(None).unwrap();
        let dir = guard.path().join("states");
        // The store as a whole, by its manifest.
        let e = StateStore::open(&dir, "physics 2").unwrap_err();
        assert!(matches!(&e, StoreError::OtherStamp { found, .. } if found == "physics 1"));
        // A single file of another stamp copied into a store, by its own header.
        fs::remove_file(dir.join(MANIFEST)).unwrap();
        let other = StateStore::open(&dir, "physics 2").unwrap();
        assert!(matches!(
            other.read(&key),
            Err(StoreError::OtherStamp { .. })
        ));
        assert!(matches!(
            other.write_manifest(None),
            Err(StoreError::OtherStamp { .. })
        ));
    }

    #[test]
    fn a_restamped_store_holds_the_same_states_under_the_new_stamp_and_refuses_a_third() {
        let (guard, s) = store("restamp", "config A");
        let key = |seed| EpisodeKey {
            tier: 2,
            seed,
            moves: 4,
            approach_frames: true,
            policy: None,
        };
        let states = vec![sample(3, Phase::Rest), sample(3, Phase::Approach)];
        s.write(&key(3), &states).unwrap();
        s.write(&key(5), &[]).unwrap();
        let before = s.write_manifest(None).unwrap();
        let dir = guard.path().join("states");
        // A store of a third stamp is not taken over.
        assert!(matches!(
            restamp(&dir, "config C", "config B"),
            Err(StoreError::OtherStamp { .. })
        ));
        // One file restamped already (a run stopped half way): resumed, not refused.
        let b = StateStore {
            dir: dir.clone(),
            stamp: "config B".into(),
        };
        b.write(&key(5), &[]).unwrap();
        assert_eq!(restamp(&dir, "config A", "config B").unwrap(), 1);
        let b = StateStore::open(&dir, "config B").unwrap();
        assert_eq!(b.read(&key(3)).unwrap(), Some(states));
        let after = b.manifest().unwrap().unwrap();
        assert_eq!(after.stamp, "config B");
        assert_eq!(
            (after.train_states, after.episodes, after.runs),
            (before.train_states, before.episodes, before.runs)
        );
        assert!(StateStore::open(&dir, "config A").is_err());
        // Run again: nothing left to rewrite.
        assert_eq!(restamp(&dir, "config A", "config B").unwrap(), 0);
    }

    #[test]
    fn the_stamp_ignores_what_cannot_move_the_cable_and_follows_what_can() {
        let base = StackConfig::defaults().unwrap();
        let mut plumbing = base.clone();
        plumbing.record.enabled = !plumbing.record.enabled;
        plumbing.ipc.namespace.push('x');
        plumbing.planner.journal_dir.push_str("/elsewhere");
        plumbing.perception.models_dir.push_str("/elsewhere");
        assert_eq!(stamp(&plumbing), stamp(&base));
        let mut pull = base.clone();
        pull.planner.pull_distance_px += 1.0;
        assert_ne!(stamp(&pull), stamp(&base));
        let mut grasp = base.clone();
        grasp.arm.grasp_height_m += 0.001;
        assert_ne!(stamp(&grasp), stamp(&base));
    }

    #[test]
    fn a_store_path_names_its_episode() {
        let key = EpisodeKey {
            tier: 5,
            seed: 42,
            moves: 4,
            approach_frames: true,
            policy: None,
        };
        let rel = Path::new("t5").join(key.file_name());
        assert_eq!(rel, Path::new("t5/s00042-m4a.bin.zst"));
        assert_eq!(EpisodeKey::of_path(&rel), Some(key));
        assert_eq!(
            EpisodeKey::of_path(Path::new("t5/s00042-m0.bin.zst")).map(|k| k.approach_frames),
            Some(false)
        );
        assert_eq!(
            EpisodeKey::of_path(Path::new("t5/s00042-m4a.bin.zst.part")),
            None
        );
        assert_eq!(EpisodeKey::of_path(Path::new("manifest.json")), None);
        // A DAgger round's episode: named by the digest of the models that drove it.
        let policy = EpisodeKey::policy(3, 7, 0x00ab_cdef);
        let rel = Path::new("t3").join(policy.file_name());
        assert_eq!(rel, Path::new("t3/s00007-p00abcdef.bin.zst"));
        assert_eq!(EpisodeKey::of_path(&rel), Some(policy));
        assert_eq!(
            EpisodeKey::of_path(Path::new("t3/s00007-pabc.bin.zst")),
            None
        );
    }

    #[test]
    fn the_models_digest_changes_with_any_byte_of_any_model() {
        let (a, b) = (vec![1u8, 2, 3], vec![4u8, 5]);
        let d = models_digest(&[&a, &b]);
        assert_eq!(d, models_digest(&[&a, &b]));
        assert_ne!(d, models_digest(&[&b, &a]));
        assert_ne!(d, models_digest(&[&a, &[4u8, 6]]));
    }
}
