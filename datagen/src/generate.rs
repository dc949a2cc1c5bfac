//! Writes a whole dataset (training/DATASETS.md): for each split, the cable states of its
//! episodes, then the HULK frames with their keypoints, the LOKI crops (from those frames and
//! from synthetic cylinders) and the SPiDERMan frames with their crossing counts. Work is shared
//! between threads by index; every item draws from its own seeded stream, so the output does
//! not depend on the thread count.

use std::fs;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use sim::CameraModel;
use sim::cable::CableParams;
use sim::knots::Tier;
use sim::rng::Rng;
use sim::topology::CableGraph;
use sim::world::World;
use stack_config::StackConfig;

use crate::cylinders::{CROP_PX, cylinder_crop};
use crate::episodes::{CableSample, Phase, Untieable, episode, knot_world};
use crate::loops::looped_cable;
use crate::preset::{CROP_JITTER_PX, Preset, SplitPlan, is_held_out, is_selection};
use crate::states::write_states;
use crate::store::{self, EpisodeKey, RunRecord, StateStore, StoreError};
use crate::views::{
    Keypoints, Variation, keypoints, place, place_with_tools, render_cable, render_scene_as,
};
use crate::write;

const W: usize = 640;
const H: usize = 480;

/// Spheres closer than this to where they were count as not moved, m: a state that moved no
/// sphere further is the one before it again.
const SAME_STATE_M: f64 = 0.0005;

/// `states` without those that repeat the one kept before them: a policy asks again without
/// moving after a refused command, and sees the same cable.
fn distinct_in_turn(states: Vec<CableSample>) -> Vec<CableSample> {
    let mut kept: Vec<CableSample> = Vec::with_capacity(states.len());
    for s in states {
        let repeat = kept.last().is_some_and(|k| {
            k.points.len() == s.points.len()
                && k.points.iter().zip(&s.points).all(|(a, b)| {
                    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() < SAME_STATE_M
                })
        });
        if !repeat {
            kept.push(s);
        }
    }
    kept
}

/// The held-out split's states at rest, one JSON object per line (see `states`).
pub const HELDOUT_STATES: &str = "heldout_states.jsonl";

/// Streams of random numbers, one per kind of item.
const HULK_STREAM: u64 = 1 << 40;
const CYLINDER_STREAM: u64 = 2 << 40;
const DENSITY_STREAM: u64 = 3 << 40;
const LOOP_STREAM: u64 = 4 << 40;
/// Each varied frame's `Variation`, its own stream: the default-look frames stay as they were.
const VARIATION_STREAM: u64 = 5 << 40;
const DENSITY_VARIATION_STREAM: u64 = VARIATION_STREAM + DENSITY_STREAM;

/// What was written, for the manifest and the log.
#[derive(Debug, Default, Clone)]
pub struct Counts {
    /// The knot seeds the split's states come from, first and last, and how many: the
    /// train split takes every kept training episode, not only its plan's seeds.
    pub seeds: [u64; 3],
    pub states: usize,
    /// Of `states`: taken during a primitive's approach (tools in view).
    pub approach_states: usize,
    /// Of `states`: visited by the learned policy.
    pub policy_states: usize,
    pub hulk_frames: usize,
    pub hulk_with_node_deletion: usize,
    pub loki_crops: usize,
    pub density_frames: usize,
}

/// Runs `f` on 0..n over `threads` threads; results in index order, or the first error.
fn par_map<T: Send>(
    n: usize,
    threads: usize,
    f: impl Fn(usize) -> Result<T, String> + Sync,
) -> Result<Vec<T>, String> {
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<(usize, T)>> = Mutex::new(Vec::with_capacity(n));
    let failure: Mutex<Option<String>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n || failure.lock().expect("not poisoned").is_some() {
                        break;
                    }
                    match f(i) {
                        Ok(v) => done.lock().expect("not poisoned").push((i, v)),
                        Err(e) => {
                            failure.lock().expect("not poisoned").get_or_insert(e);
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().expect("not poisoned") {
        return Err(e);
    }
    let mut done = done.into_inner().expect("not poisoned");
    done.sort_by_key(|(i, _)| *i);
    Ok(done.into_iter().map(|(_, v)| v).collect())
}

fn mkdirs(dir: &Path, subs: &[&str]) -> Result<(), String> {
    for s in subs {
        fs::create_dir_all(dir.join(s)).map_err(|e| format!("{}: {e}", dir.join(s).display()))?;
    }
    Ok(())
}

fn io<T>(what: &Path, r: std::io::Result<T>) -> Result<T, String> {
    r.map_err(|e| format!("{}: {e}", what.display()))
}

/// A LOKI crop taken from a frame, with its label.
struct FrameCrop {
    rgb: Vec<u8>,
    angle_deg: f64,
    offset: [f64; 2],
}

/// The 60 x 60 crop whose centre is nearest `centre`, clamped inside the frame, and its
/// top-left pixel.
fn crop_frame(frame: &[u8], centre: [f64; 2]) -> (Vec<u8>, [usize; 2]) {
    let half = CROP_PX as f64 / 2.0;
    let x0 = (centre[0] - half).round().clamp(0.0, (W - CROP_PX) as f64) as usize;
    let y0 = (centre[1] - half).round().clamp(0.0, (H - CROP_PX) as f64) as usize;
    let mut out = Vec::with_capacity(CROP_PX * CROP_PX * 3);
    for y in y0..y0 + CROP_PX {
        out.extend_from_slice(&frame[(y * W + x0) * 3..(y * W + x0 + CROP_PX) * 3]);
    }
    (out, [x0, y0])
}

pub struct Generator {
    pub camera: CameraModel,
    pub config: StackConfig,
    pub threads: usize,
    /// Kept episodes' states (see [`Generator::with_store`]): a run that is stopped resumes,
    /// a rerun renders again without simulating again, and the train split renders every
    /// kept training episode, the DAgger rounds' (`evaluation`'s `dagger --states`) with them.
    pub store: Option<StateStore>,
    /// Settled knots kept as files, read instead of generated (see [`knot_world`]).
    pub kept_knots: Option<std::path::PathBuf>,
}

impl Generator {
    pub fn new(config: StackConfig, threads: usize) -> Result<Self, String> {
        let camera = calibration::sim_camera::camera_from_calibration(&config.calibration)
            .map_err(|e| e.to_string())?;
        Ok(Self {
            camera,
            config,
            threads,
            store: None,
            kept_knots: None,
        })
    }

    /// Keeps episodes' states in the store in `dir` (see [`crate::store`]): what it holds is
    /// read, never simulated again, and what is simulated is added. A store made under another
    /// stamp (physics, generator, configuration) is refused.
    pub fn with_store(mut self, dir: &Path) -> Result<Self, StoreError> {
        self.store = Some(StateStore::open(dir, &store::stamp(&self.config))?);
        Ok(self)
    }

    /// One episode's states: from the cache when it has them, else simulated (and cached).
    fn episode_states(
        &self,
        plan: &SplitPlan,
        tier: Tier,
        seed: u64,
    ) -> Result<Vec<CableSample>, String> {
        let kept = self.kept_knots.as_deref();
        self.episode_states_from(plan, tier, seed, &|t, s| knot_world(t, s, kept))
    }

    /// [`Self::episode_states`] with the knot's world from `knot`.
    fn episode_states_from(
        &self,
        plan: &SplitPlan,
        tier: Tier,
        seed: u64,
        knot: &dyn Fn(Tier, u64) -> Result<World, Untieable>,
    ) -> Result<Vec<CableSample>, String> {
        let key = EpisodeKey {
            tier: tier.number(),
            seed,
            moves: plan.moves,
            approach_frames: plan.approach_frames,
            policy: None,
        };
        if let Some(store) = &self.store
            && let Some(states) = store.read(&key).map_err(|e| e.to_string())?
        {
            return Ok(states);
        }
        let states = match knot(tier, seed) {
            Ok(world) => episode(
                &self.config,
                world,
                tier,
                seed,
                plan.moves,
                plan.approach_frames,
            )?,
            Err(untieable) => {
                // Seeded, so it stays so: kept as an episode without states.
                tracing::warn!("no states from {untieable}");
                Vec::new()
            }
        };
        if let Some(store) = &self.store {
            store.write(&key, &states).map_err(|e| e.to_string())?;
        }
        Ok(states)
    }

    /// Simulates the episodes of `seeds` (every tier, `plan`'s moves) that the store does not
    /// hold yet and keeps them; the kept ones are skipped. Returns what the run added, at what
    /// rate, as the manifest records it.
    pub fn add_seeds(
        &self,
        plan: &SplitPlan,
        seeds: std::ops::RangeInclusive<u64>,
    ) -> Result<RunRecord, String> {
        let store = self
            .store
            .as_ref()
            .ok_or("adding seeds needs a store of kept states (--states)")?;
        let started = Instant::now();
        let missing: Vec<(Tier, u64)> = seeds
            .clone()
            .flat_map(|seed| Tier::ALL.into_iter().map(move |t| (t, seed)))
            .filter(|&(t, seed)| {
                !store.has(&EpisodeKey {
                    tier: t.number(),
                    seed,
                    moves: plan.moves,
                    approach_frames: plan.approach_frames,
                    policy: None,
                })
            })
            .collect();
        tracing::info!(
            "seeds {}-{}: {} of {} episodes to simulate, the rest kept",
            seeds.start(),
            seeds.end(),
            missing.len(),
            (seeds.end() - seeds.start())
                .saturating_add(1)
                .saturating_mul(Tier::ALL.len() as u64)
        );
        let started_unix_ns = store::unix_now_ns();
        let record = |episodes: usize, states: usize, finished: bool| {
            RunRecord::measured(
                started_unix_ns,
                started,
                [*seeds.start(), *seeds.end()],
                (episodes, states),
                self.threads,
                finished,
            )
        };
        // The tally of finished episodes and their states; the manifest is rewritten under
        // its lock after each, so a run stopped at any point leaves it true to the files.
        let tally = Mutex::new((0usize, 0usize));
        par_map(missing.len(), self.threads, |i| {
            let (tier, seed) = missing[i];
            let n = self.episode_states(plan, tier, seed)?.len();
            let mut t = tally.lock().expect("not poisoned");
            *t = (t.0 + 1, t.1 + n);
            let run = record(t.0, t.1, false);
            store
                .write_manifest(Some(run.clone()))
                .map_err(|e| e.to_string())?;
            tracing::info!(
                "tier {} seed {seed}: {n} states kept ({}/{} episodes, {} states, {:.1} a minute)",
                tier.number(),
                t.0,
                missing.len(),
                t.1,
                run.states_per_minute
            );
            Ok(())
        })?;
        let (episodes, states) = tally.into_inner().expect("not poisoned");
        let run = record(episodes, states, true);
        store
            .write_manifest(Some(run.clone()))
            .map_err(|e| e.to_string())?;
        Ok(run)
    }

    /// Writes the preset's dataset under `out` and returns what each split holds.
    pub fn run(&self, preset: &Preset, out: &Path) -> Result<Vec<(String, Counts)>, String> {
        let started = Instant::now();
        let mut all = Vec::new();
        let [train, val, select] = &preset.splits;
        let varied = val.varied_twin();
        // In the order of their random streams: select came last, so the others' frames are
        // what they were before it.
        let plans: Vec<&SplitPlan> = vec![train, val, &varied, select];
        for (k, plan) in plans.iter().enumerate() {
            let t = Instant::now();
            let counts = self.split(plan, k as u64 + 1, out)?;
            tracing::info!(
                "{}: {counts:?} in {:.0} s",
                plan.name,
                t.elapsed().as_secs_f64()
            );
            all.push((plan.name.to_string(), counts));
        }
        self.reference(&out.join("spiderman"))?;
        if let Some(store) = &self.store {
            // The preset's seeds that were missing were simulated and kept: count them.
            store.write_manifest(None).map_err(|e| e.to_string())?;
        }
        let manifest = manifest(
            preset,
            &plans,
            &all,
            started.elapsed().as_secs_f64(),
            self.threads,
        );
        let path = out.join("manifest.json");
        io(&path, write::text(&path, &manifest))?;
        Ok(all)
    }

    fn states(&self, plan: &SplitPlan) -> Result<Vec<CableSample>, String> {
        let mut episodes: Vec<(Tier, u64)> = plan
            .seeds
            .clone()
            .flat_map(|seed| Tier::ALL.into_iter().map(move |t| (t, seed)))
            .collect();
        let mut policy_episodes = Vec::new();
        if plan.name == "train"
            && let Some(store) = &self.store
        {
            // Every kept training episode of this plan renders, not only the preset's seeds:
            // the data accumulates over runs.
            for key in store.episodes().map_err(|e| e.to_string())? {
                if key.policy.is_some() && trains(key.seed) {
                    policy_episodes.push(key);
                    continue;
                }
                let same_plan = key.policy.is_none()
                    && key.moves == plan.moves
                    && key.approach_frames == plan.approach_frames;
                if let Some(tier) = Tier::from_number(key.tier)
                    && same_plan
                    && trains(key.seed)
                    && !episodes.contains(&(tier, key.seed))
                {
                    episodes.push((tier, key.seed));
                }
            }
            episodes.sort_by_key(|&(t, seed)| (seed, t.number()));
        }
        let finished = AtomicUsize::new(0);
        let per_episode = par_map(episodes.len(), self.threads, |i| {
            let (tier, seed) = episodes[i];
            let states = self.episode_states(plan, tier, seed);
            let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
            if n.is_multiple_of(25) || n == episodes.len() {
                tracing::info!("{}: {n}/{} episodes", plan.name, episodes.len());
            }
            states
        })?;
        let untieable = per_episode.iter().filter(|s| s.is_empty()).count();
        if untieable > 0 {
            tracing::warn!(
                "{}: {untieable} of {} episodes without states (their knots cannot be tied)",
                plan.name,
                episodes.len()
            );
        }
        let mut states: Vec<CableSample> = per_episode.into_iter().flatten().collect();
        // The policy's states of every kept DAgger round train; the held-out split stays the
        // oracle's episodes.
        if let Some(store) = &self.store
            && !policy_episodes.is_empty()
        {
            let before = states.len();
            for key in &policy_episodes {
                let kept = store.read(key).map_err(|e| e.to_string())?;
                states.extend(distinct_in_turn(kept.unwrap_or_default()));
            }
            tracing::info!(
                "{}: {} states the policy visited, from {} kept DAgger episodes",
                plan.name,
                states.len() - before,
                policy_episodes.len()
            );
        }
        Ok(states)
    }

    fn split(&self, plan: &SplitPlan, salt: u64, out: &Path) -> Result<Counts, String> {
        let states = self.states(plan)?;
        if plan.name == "val" {
            // The held-out states a decision sees (tools at home), small enough to ship with
            // the models: their test renders them again and checks HULK's accuracy on them.
            let rest: Vec<CableSample> = states
                .iter()
                .filter(|s| s.phase == Phase::Rest)
                .cloned()
                .collect();
            write_states(&out.join(HELDOUT_STATES), &rest)?;
        }
        let root = split_rng(salt);
        let hulk_dir = out.join("hulk").join(plan.name);
        let loki_dir = out.join("loki").join(plan.name);
        let density_dir = out.join("spiderman").join(plan.name);
        mkdirs(&hulk_dir, &["images", "keypoints"])?;
        mkdirs(&loki_dir, &["crops"])?;
        mkdirs(&density_dir, &["images"])?;

        // HULK frames, and LOKI crops around each of their keypoints.
        let hulk_jobs = states.len() * plan.hulk_views;
        let hulk = par_map(hulk_jobs, self.threads, |j| {
            let state = &states[j / plan.hulk_views];
            let mut rng = root.fork(HULK_STREAM + j as u64);
            let variation = hulk_variation(plan, &root, j);
            let (rgb, kp) = self.hulk_frame(state, variation.as_ref(), &mut rng)?;
            let path = hulk_dir.join("images").join(format!("{j:05}.png"));
            io(&path, write::png_rgb(&path, &rgb, W as u32, H as u32))?;
            let mut flat = [f32::NAN; 8];
            for (k, p) in kp.pixels.iter().enumerate() {
                if let Some(p) = p {
                    flat[2 * k] = p[0] as f32;
                    flat[2 * k + 1] = p[1] as f32;
                }
            }
            let path = hulk_dir.join("keypoints").join(format!("{j:05}.npy"));
            io(&path, write::npy_f32(&path, &[4, 2], &flat))?;
            let mut crops = Vec::new();
            for (p, angle) in kp.pixels.iter().zip(kp.angles_deg) {
                let (Some(p), Some(angle_deg)) = (p, angle) else {
                    continue;
                };
                let centre = [
                    p[0] + rng.uniform(-CROP_JITTER_PX, CROP_JITTER_PX),
                    p[1] + rng.uniform(-CROP_JITTER_PX, CROP_JITTER_PX),
                ];
                let (crop, [x0, y0]) = crop_frame(&rgb, centre);
                let half = CROP_PX as f64 / 2.0;
                crops.push(FrameCrop {
                    rgb: crop,
                    angle_deg,
                    offset: [p[0] - x0 as f64 - half, p[1] - y0 as f64 - half],
                });
            }
            let row = format!(
                "{j},{},{},{},{},{},{},{},{}",
                state.tier,
                state.seed,
                state.step,
                j % plan.hulk_views,
                state.crossings,
                state.source.name(),
                state.phase.name(),
                look_name(variation.is_some())
            );
            Ok((row, kp.pixels[2].is_some(), crops))
        })?;
        let seeds: std::collections::BTreeSet<u64> = states.iter().map(|s| s.seed).collect();
        let mut counts = Counts {
            seeds: [
                seeds.first().copied().unwrap_or(0),
                seeds.last().copied().unwrap_or(0),
                seeds.len() as u64,
            ],
            states: states.len(),
            approach_states: states.iter().filter(|s| s.phase == Phase::Approach).count(),
            policy_states: states
                .iter()
                .filter(|s| s.source == crate::episodes::Source::Policy)
                .count(),
            hulk_frames: hulk.len(),
            ..Default::default()
        };
        let mut hulk_rows = Vec::with_capacity(hulk.len());
        let mut loki_rows = Vec::new();
        let mut write_crop = |rgb: &[u8], angle: f64, offset: [f64; 2], source: &str| {
            let i = loki_rows.len();
            let path = loki_dir.join("crops").join(format!("{i:05}.png"));
            io(
                &path,
                write::png_rgb(&path, rgb, CROP_PX as u32, CROP_PX as u32),
            )?;
            loki_rows.push(format!(
                "{i},{angle:.4},{:.4},{:.4},{source}",
                offset[0], offset[1]
            ));
            Ok::<(), String>(())
        };
        for (row, has_nd, crops) in hulk {
            hulk_rows.push(row);
            counts.hulk_with_node_deletion += has_nd as usize;
            for c in crops {
                write_crop(&c.rgb, c.angle_deg, c.offset, "frame")?;
            }
        }
        let path = hulk_dir.join("meta.csv");
        io(
            &path,
            write::csv(
                &path,
                "index,tier,seed,step,view,crossings,source,phase,look",
                &hulk_rows,
            ),
        )?;

        // LOKI crops of synthetic cylinders.
        let params = CableParams::default();
        let spacing = params.spacing();
        let cylinders = par_map(plan.cylinder_crops, self.threads, |j| {
            let mut rng = root.fork(CYLINDER_STREAM + j as u64);
            cylinder_crop(
                &self.camera,
                params.radius,
                spacing,
                CROP_JITTER_PX,
                &mut rng,
            )
        })?;
        for c in &cylinders {
            write_crop(&c.rgb, c.angle_deg, c.offset, "cylinders")?;
        }
        counts.loki_crops = loki_rows.len();
        let path = loki_dir.join("labels.csv");
        io(
            &path,
            write::csv(
                &path,
                "index,angle_deg,offset_x,offset_y,source",
                &loki_rows,
            ),
        )?;

        // SPiDERMan frames: the episodes' states at rest in new placements (perception scores
        // frames with the tools at home), and looped knot-free cables.
        let resting: Vec<&CableSample> = states.iter().filter(|s| s.phase == Phase::Rest).collect();
        let state_jobs = resting.len() * plan.density_views;
        let density = par_map(state_jobs + plan.looped_cables, self.threads, |j| {
            let (points, radius, tier, seed, step, crossings, mut rng) = if j < state_jobs {
                let s = resting[j / plan.density_views];
                let rng = root.fork(DENSITY_STREAM + j as u64);
                (
                    s.points.clone(),
                    s.radius,
                    s.tier,
                    s.seed,
                    s.step,
                    s.crossings,
                    rng,
                )
            } else {
                let k = (j - state_jobs) as u64;
                let mut rng = root.fork(LOOP_STREAM + k);
                let loops = (k % 4) as u32;
                let length = rng.uniform(0.17, 0.22) + 0.03 * loops as f64;
                let cable = looped_cable(loops, length, params.radius, spacing, &mut rng);
                let crossings = CableGraph::from_cable(&cable, params.radius).crossing_count();
                (cable, params.radius, 0, k, 0, crossings, rng)
            };
            let view =
                (if j < state_jobs { j } else { j - state_jobs }) % plan.density_views.max(1);
            let variation = plan
                .is_varied(view, plan.density_views)
                .then(|| Variation::draw(&mut root.fork(DENSITY_VARIATION_STREAM + j as u64)));
            let camera = variation
                .as_ref()
                .map_or(self.camera, |v| v.camera(&self.camera));
            let placed = place(&points, &camera, &mut rng);
            let mut rgb = vec![0u8; W * H * 3];
            render_scene_as(
                variation.as_ref(),
                &placed,
                radius,
                [None, None],
                &camera,
                rng.next_u64(),
                &mut rgb,
            )?;
            let path = density_dir.join("images").join(format!("{j:05}.png"));
            io(&path, write::png_rgb(&path, &rgb, W as u32, H as u32))?;
            Ok(format!(
                "{j},{crossings},{tier},{seed},{step},{}",
                look_name(variation.is_some())
            ))
        })?;
        counts.density_frames = density.len();
        let path = density_dir.join("meta.csv");
        io(
            &path,
            write::csv(&path, "index,crossings,tier,seed,step,look", &density),
        )?;
        Ok(counts)
    }

    /// HULK frame `j` of the split `plan` salted `salt` (the `salt` and `j` of its `meta.csv`
    /// row's split and index) rendered from `state`: the frame the generator wrote for it. A
    /// kept state renders to the same frame in every later run.
    pub fn render_hulk_frame(
        &self,
        state: &CableSample,
        plan: &SplitPlan,
        salt: u64,
        j: usize,
    ) -> Result<(Vec<u8>, Keypoints), String> {
        let root = split_rng(salt);
        let variation = hulk_variation(plan, &root, j);
        self.hulk_frame(
            state,
            variation.as_ref(),
            &mut root.fork(HULK_STREAM + j as u64),
        )
    }

    /// A HULK frame of `state` in a placement and appearance drawn from `rng`, varied by
    /// `variation` where given, and its labels (through the camera the frame is seen by).
    fn hulk_frame(
        &self,
        state: &CableSample,
        variation: Option<&Variation>,
        rng: &mut Rng,
    ) -> Result<(Vec<u8>, Keypoints), String> {
        let camera = variation.map_or(self.camera, |v| v.camera(&self.camera));
        let tools = state.tools.map(|t| t.map(|t| t.gripper()));
        let (placed, placed_tools) = place_with_tools(&state.points, tools, &camera, rng);
        let kp = keypoints(&placed, state.radius, &camera);
        let mut rgb = vec![0u8; W * H * 3];
        render_scene_as(
            variation,
            &kp.ordered,
            state.radius,
            placed_tools,
            &camera,
            rng.next_u64(),
            &mut rgb,
        )?;
        Ok((rgb, kp))
    }

    /// I_ref: a knot-free cable with a single crossing, at the centre of the view.
    fn reference(&self, dir: &Path) -> Result<(), String> {
        let params = CableParams::default();
        let mut rng = Rng::new(0x1_4ef);
        let cable = looped_cable(1, 0.17, params.radius, params.spacing(), &mut rng);
        let crossings = CableGraph::from_cable(&cable, params.radius).crossing_count();
        if crossings != 1 {
            return Err(format!(
                "the reference cable has {crossings} crossings, not 1"
            ));
        }
        let mut rgb = vec![0u8; W * H * 3];
        render_cable(&cable, params.radius, &self.camera, 1, &mut rgb)?;
        let path = dir.join("ref.png");
        io(&path, write::png_rgb(&path, &rgb, W as u32, H as u32))
    }
}

/// The variation of HULK frame `j` of `plan`, drawn from the split's stream `root`; None for a
/// frame in the default look.
fn hulk_variation(plan: &SplitPlan, root: &Rng, j: usize) -> Option<Variation> {
    plan.is_varied(j % plan.hulk_views, plan.hulk_views)
        .then(|| Variation::draw(&mut root.fork(VARIATION_STREAM + j as u64)))
}

/// The `look` column of a frame's row.
fn look_name(varied: bool) -> &'static str {
    if varied { "varied" } else { "default" }
}

/// Whether a kept episode of `seed` belongs to the training split: neither held out nor one the
/// trainers select on.
fn trains(seed: u64) -> bool {
    !is_held_out(seed) && !is_selection(seed)
}

/// The random stream of a split (1: train, 2: val, 3: val_varied, 4: select): every frame's placement and look forks
/// from it by the frame's index.
fn split_rng(salt: u64) -> Rng {
    Rng::new(0x5eed_da7a ^ salt)
}

fn manifest(
    preset: &Preset,
    plans: &[&SplitPlan],
    splits: &[(String, Counts)],
    seconds: f64,
    threads: usize,
) -> String {
    let mut s = format!(
        "{{\n  \"generator\": \"datagen {}\",\n  \"preset\": \"{}\",\n  \"threads\": {threads},\n  \"seconds\": {seconds:.1},\n  \"splits\": {{\n",
        env!("CARGO_PKG_VERSION"),
        preset.name
    );
    for (k, ((name, c), plan)) in splits.iter().zip(plans).enumerate() {
        s.push_str(&format!(
            "    \"{name}\": {{\"seeds\": [{}, {}], \"seed_count\": {}, \"tiers\": [1, 2, 3, 4, 5], \"oracle_moves\": {}, \"varied_views\": {}, \"states\": {}, \"approach_states\": {}, \"policy_states\": {}, \"hulk_frames\": {}, \"hulk_with_node_deletion\": {}, \"loki_crops\": {}, \"density_frames\": {}}}{}\n",
            c.seeds[0],
            c.seeds[1],
            c.seeds[2],
            plan.moves,
            plan.varied_views,
            c.states,
            c.approach_states,
            c.policy_states,
            c.hulk_frames,
            c.hulk_with_node_deletion,
            c.loki_crops,
            c.density_frames,
            if k + 1 < splits.len() { "," } else { "" }
        ));
    }
    s.push_str("  }\n}\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_that_repeats_the_one_before_is_dropped() {
        use crate::episodes::Source;
        let at = |x: f64| {
            CableSample::at_rest(
                1,
                1,
                0,
                Source::Policy,
                vec![[x, 0.0, 0.0], [x + 0.01, 0.0, 0.0]],
            )
        };
        let kept = distinct_in_turn(vec![at(0.0), at(0.0001), at(0.003), at(0.0)]);
        let xs: Vec<f64> = kept.iter().map(|s| s.points[0][0]).collect();
        // The second moved 0.1 mm: the same state; the last came back, after another.
        assert_eq!(xs, [0.0, 0.003, 0.0]);
    }

    #[test]
    fn a_seed_whose_knot_cannot_be_tied_gives_no_states_and_stays_cached_so() {
        // Tier 2 seed 13: every draw at every slack is too short for its knot (it stopped the
        // whole dataset once). The generator takes 100 s to find that out on 2 cores; here the
        // knot source gives its answer at once, and counts how often it is asked.
        let guard = test_support::temp_dir("datagen_untie");
        let dir = guard.path().join("states");
        let config = StackConfig::defaults().unwrap();
        let g = Generator::new(config, 1).unwrap().with_store(&dir).unwrap();
        let plan = Preset::named("full").unwrap().splits[0].clone();
        let asked = std::cell::Cell::new(0);
        let untieable = |tier: Tier, seed: u64| {
            asked.set(asked.get() + 1);
            Err(Untieable {
                tier: tier.number(),
                seed,
                why: sim::knots::KnotError::TooTight,
            })
        };
        let states = g
            .episode_states_from(&plan, Tier::T2, 13, &untieable)
            .unwrap();
        assert!(states.is_empty());
        let key = EpisodeKey {
            tier: 2,
            seed: 13,
            moves: plan.moves,
            approach_frames: true,
            policy: None,
        };
        assert_eq!(g.store.as_ref().unwrap().read(&key).unwrap(), Some(vec![]));
        // The second time it is read, not tried again.
        assert!(
            g.episode_states_from(&plan, Tier::T2, 13, &untieable)
                .unwrap()
                .is_empty()
        );
        assert_eq!(asked.get(), 1, "the untieable knot was tried again");
    }

    #[test]
    fn a_kept_knot_is_the_generated_one_and_a_stale_file_is_not_used() {
        let kept = test_support::knots::dir();
        let world = knot_world(Tier::T1, 3, Some(&kept)).unwrap();
        assert_eq!(
            world.positions(),
            test_support::knots::knot(Tier::T1, 3).cable.positions()
        );
        // A file of another generator: generated instead (tier 1 seed 3 settles in a second).
        let guard = test_support::temp_dir("datagen_kept");
        let dir = guard.path();
        let text = fs::read_to_string(kept.join("t1-3.knot")).unwrap();
        let stale = text.replacen("generator ", "generator 0", 1);
        let moved = stale.replacen("\n-0.", "\n-0.1", 1);
        fs::write(dir.join("t1-3.knot"), moved).unwrap();
        let generated = knot_world(Tier::T1, 3, Some(dir)).unwrap();
        assert_eq!(generated.positions(), world.positions());
    }

    #[test]
    fn a_store_of_another_configuration_is_refused_and_its_states_kept() {
        let guard = test_support::temp_dir("datagen_store_config");
        let dir = guard.path().join("states");
        let config = StackConfig::defaults().unwrap();
        let g = Generator::new(config.clone(), 1)
            .unwrap()
            .with_store(&dir)
            .unwrap();
        let key = EpisodeKey {
            tier: 1,
            seed: 1,
            moves: 4,
            approach_frames: true,
            policy: None,
        };
        let store = g.store.as_ref().unwrap();
        store.write(&key, &[]).unwrap();
        store.write_manifest(None).unwrap();
        // The same configuration reads what it kept.
        let same = Generator::new(config.clone(), 1)
            .unwrap()
            .with_store(&dir)
            .unwrap();
        assert!(same.store.as_ref().unwrap().has(&key));
        // Another is refused whole, and nothing kept is lost.
        let mut other = config;
        other.arm.grasp_height_m += 0.001;
        let refused = Generator::new(other, 1).unwrap().with_store(&dir);
        assert!(matches!(refused, Err(StoreError::OtherStamp { .. })));
        assert!(same.store.as_ref().unwrap().has(&key));
    }

    #[test]
    fn adding_seeds_simulates_only_the_episodes_not_kept() {
        let guard = test_support::temp_dir("datagen_add_seeds");
        let dir = guard.path().join("states");
        let config = StackConfig::defaults().unwrap();
        let mut g = Generator::new(config, 2).unwrap().with_store(&dir).unwrap();
        g.kept_knots = Some(test_support::knots::dir());
        // The knots alone (no move): read from the suite's kept knots, nothing to settle.
        let mut plan = Preset::named("smoke").unwrap().splits[1].clone();
        plan.moves = 0;
        plan.approach_frames = false;
        let key = |tier, seed| EpisodeKey {
            tier,
            seed,
            moves: 0,
            approach_frames: false,
            policy: None,
        };
        // Tier 3 seed 1 is kept already, with a state of its own: it must stay as it is.
        let marker = CableSample::at_rest(
            3,
            1,
            0,
            crate::episodes::Source::Oracle,
            vec![[0.0; 3], [0.01, 0.0, 0.0]],
        );
        let store = g.store.as_ref().unwrap();
        store
            .write(&key(3, 1), std::slice::from_ref(&marker))
            .unwrap();

        let run = g.add_seeds(&plan, 1..=2).unwrap();
        assert_eq!((run.episodes, run.states), (9, 9), "10 episodes, one kept");
        assert!(run.finished);
        assert_eq!(store.read(&key(3, 1)).unwrap(), Some(vec![marker]));
        assert_eq!(
            store.read(&key(5, 2)).unwrap().unwrap()[0].points,
            knot_world(Tier::T5, 2, g.kept_knots.as_deref())
                .unwrap()
                .positions()
        );
        // Again: nothing left to simulate, and the manifest keeps both runs.
        let again = g.add_seeds(&plan, 1..=2).unwrap();
        assert_eq!((again.episodes, again.states), (0, 0));
        let m = store.manifest().unwrap().unwrap();
        assert_eq!((m.train_states, m.episodes), (10, 10));
        assert_eq!(m.runs.len(), 2);
    }
}
