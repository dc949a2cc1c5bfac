//! One query, one step of Algorithm 1: HULK's four keypoints, the contour analysis of Sec. V-B,
//! LOKI on every keypoint asked for (one batch), SPiDERMan on the frame and the density
//! comparisons asked for (one model run: the siamese scores of keyframes and I_ref are cached),
//! each stage timed against its budget.

use std::path::{Path, PathBuf};
use std::time::Instant;

use bus::fixed::FixedStr;
use bus::messages::{
    DensityDescriptor, DensityResult, FRAME_HEIGHT, FRAME_WIDTH, Frame, FrameError, ImageRef,
    ImageRefKind, KeypointKind, MAX_REFINEMENTS, PerceptionRequest, PerceptionResponse,
    PerceptionStatus, PixelPoint, Refinement, Stage,
};
use platform::clock::monotonic_ns;
use stack_config::StackConfig;

use crate::contour::{ContourAnalyzer, ContourParams};
use crate::decode::{
    HULK_DECODE_STEP, LOKI_DECODE_STEP, NotFinite, decode_angle, decode_heatmap,
    density_probability,
};
use crate::keyframes::KeyframeStore;
use crate::models::{CROP_PX, ModelError, Models};
use crate::preprocess::{Normaliser, crop_origin};

const W: usize = FRAME_WIDTH as usize;
const H: usize = FRAME_HEIGHT as usize;
/// Every [`KeypointKind`] code, as refine-mask bits.
const KNOWN_KEYPOINTS_MASK: u32 = (1 << 7) - 1;
/// I_ref, shipped with the models: a knot-free cable with a single crossing (Eq. 4).
pub const REFERENCE_IMAGE: &str = "spiderman_ref.png";

#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("reference image {path}: {detail}")]
    Reference { path: PathBuf, detail: String },
}

/// Why a query got no answer; each becomes the status and message of the error response.
#[derive(Debug, Clone, PartialEq)]
pub enum QueryError {
    BadFrame(String),
    StaleFrame(String),
    BadRequest(String),
    UnknownKeyframe(u32),
    ModelOutputInvalid(&'static str),
    Internal(String),
    NoCable(NoCable),
}

/// Why a frame shows nothing to act on (the answer's status is then
/// [`PerceptionStatus::NoCable`] and the planner commands no motion from it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoCable {
    /// No contour passed the area filter: nothing bright on the table.
    NoContour,
    /// More of the frame is over the threshold than any cable covers: not a cable on a dark
    /// table (a test pattern, a lit or bright table), so the contour is not the cable's.
    TooBright { bright_px: u32, max_px: u32 },
    /// Neither endpoint heatmap has a confident peak.
    NoEndpoint { confidence: f32, min: f32 },
}

impl std::fmt::Display for NoCable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoCable::NoContour => write!(f, "no cable in view: no contour on the table"),
            NoCable::TooBright { bright_px, max_px } => write!(
                f,
                "no cable in view: {bright_px} px over the threshold (a cable covers at most {max_px}): not a cable on a dark table"
            ),
            NoCable::NoEndpoint { confidence, min } => write!(
                f,
                "no cable in view: HULK's best endpoint confidence {confidence:.3} is under {min:.3}"
            ),
        }
    }
}

/// The limits [`cable_in_view`] checks a frame against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PresenceLimits {
    pub max_bright_px: u32,
    pub min_end_confidence: f32,
}

/// Whether the frame shows a cable to act on, from the contour analysis and HULK's endpoint
/// confidences. HULK always answers with its best guess, so its points alone cannot say that
/// nothing is there; the contour alone is fooled by any bright scene.
pub fn cable_in_view(
    keypoints: &[bus::messages::Keypoint; 4],
    contour: &bus::messages::ContourAnalysis,
    limits: PresenceLimits,
) -> Result<(), NoCable> {
    if contour.bright_px > limits.max_bright_px {
        return Err(NoCable::TooBright {
            bright_px: contour.bright_px,
            max_px: limits.max_bright_px,
        });
    }
    if contour.found == 0 {
        return Err(NoCable::NoContour);
    }
    let ends = [KeypointKind::Left, KeypointKind::Right];
    let best = ends
        .iter()
        .map(|k| keypoints[k.code() as usize].confidence)
        .fold(0.0f32, f32::max);
    if best < limits.min_end_confidence {
        return Err(NoCable::NoEndpoint {
            confidence: best,
            min: limits.min_end_confidence,
        });
    }
    Ok(())
}

impl QueryError {
    pub fn status(&self) -> PerceptionStatus {
        match self {
            QueryError::BadFrame(_) => PerceptionStatus::BadFrame,
            QueryError::StaleFrame(_) => PerceptionStatus::StaleFrame,
            QueryError::BadRequest(_) => PerceptionStatus::BadRequest,
            QueryError::UnknownKeyframe(_) => PerceptionStatus::UnknownKeyframe,
            QueryError::ModelOutputInvalid(_) => PerceptionStatus::ModelOutputInvalid,
            QueryError::Internal(_) => PerceptionStatus::InternalError,
            QueryError::NoCable(_) => PerceptionStatus::NoCable,
        }
    }
}

impl std::fmt::Display for QueryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            QueryError::BadFrame(m) | QueryError::StaleFrame(m) => write!(f, "{m}"),
            QueryError::BadRequest(m) => write!(f, "bad request: {m}"),
            QueryError::UnknownKeyframe(t) => write!(
                f,
                "keyframe {t} is neither stored nor carried by the request"
            ),
            QueryError::ModelOutputInvalid(model) => write!(f, "{model} gave NaN or infinity"),
            QueryError::Internal(m) => write!(f, "internal error: {m}"),
            QueryError::NoCable(why) => write!(f, "{why}"),
        }
    }
}

impl From<FrameError> for QueryError {
    fn from(e: FrameError) -> Self {
        match e {
            FrameError::Stale { .. } => QueryError::StaleFrame(e.to_string()),
            _ => QueryError::BadFrame(e.to_string()),
        }
    }
}

/// Counters for the status line and the log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PipelineStats {
    pub answered: u64,
    pub errors: u64,
    /// Runs over budget, per [`Stage`] code.
    pub over_budget: [u64; 4],
}

pub struct Perception {
    models: Models,
    contour: ContourAnalyzer,
    normaliser: Normaliser,
    /// The normalised frame, shared by HULK and SPiDERMan.
    frame_input: Vec<f32>,
    crop_input: Vec<f32>,
    keyframes: KeyframeStore,
    /// The episode the keyframes belong to.
    episode_id: Option<u64>,
    reference_score: f32,
    budgets_ns: [u64; 4],
    density_threshold: f64,
    presence: PresenceLimits,
    max_frame_age_ns: u64,
    pub stats: PipelineStats,
}

impl Perception {
    /// Loads the models of `config.perception.models_dir` and scores I_ref.
    pub fn start(config: &StackConfig) -> Result<Self, StartError> {
        let p = &config.perception;
        let dir = Path::new(&p.models_dir);
        let mut models = Models::load_on(dir, p.threads, p.device)?;
        if let Some(why) = &models.fallback {
            tracing::warn!("{why}");
        }
        let normaliser = Normaliser::new();
        let mut frame_input = vec![0.0f32; 3 * W * H];
        let ref_path = dir.join(REFERENCE_IMAGE);
        let ref_rgb = read_rgb_png(&ref_path).map_err(|detail| StartError::Reference {
            path: ref_path.clone(),
            detail,
        })?;
        normaliser.frame(&ref_rgb, W, H, &mut frame_input);
        let reference_score = models.spiderman(&frame_input, 1, |s| s[0])?;
        if !reference_score.is_finite() {
            return Err(StartError::Reference {
                path: ref_path,
                detail: "SPiDERMan scores it NaN".into(),
            });
        }
        let ms = |v: f64| (v * 1e6) as u64;
        Ok(Self {
            models,
            contour: ContourAnalyzer::new(ContourParams::from_config(config)),
            normaliser,
            frame_input,
            crop_input: vec![0.0f32; MAX_REFINEMENTS * 3 * CROP_PX * CROP_PX],
            keyframes: KeyframeStore::default(),
            episode_id: None,
            reference_score,
            budgets_ns: [
                ms(p.budget_hulk_ms),
                ms(p.budget_loki_ms),
                ms(p.budget_density_ms),
                ms(p.budget_contour_ms),
            ],
            density_threshold: p.density_threshold,
            presence: PresenceLimits {
                max_bright_px: p.max_bright_px,
                min_end_confidence: p.min_end_confidence as f32,
            },
            max_frame_age_ns: ms(config.ipc.max_frame_age_ms),
            stats: PipelineStats::default(),
        })
    }

    pub fn reference_score(&self) -> f32 {
        self.reference_score
    }

    pub fn keyframes(&self) -> &KeyframeStore {
        &self.keyframes
    }

    pub fn threads(&self) -> usize {
        self.models.threads
    }

    /// Answers `request` about `frame` into `response` (every field written): the full answer,
    /// or an error status with a message. Never panics on what the request or frame hold.
    pub fn answer(
        &mut self,
        request: &PerceptionRequest,
        frame: &Frame,
        response: &mut PerceptionResponse,
    ) {
        *response = PerceptionResponse {
            request_id: request.request_id,
            frame_seq: frame.seq,
            frame_capture_ns: frame.capture_time_ns,
            ..Default::default()
        };
        match self.run(request, frame, response) {
            Ok(()) => self.stats.answered += 1,
            Err(e) => {
                self.stats.errors += 1;
                let seen = *response;
                *response = error_response(seen.request_id, &e);
                response.frame_seq = seen.frame_seq;
                response.frame_capture_ns = seen.frame_capture_ns;
                response.timings = seen.timings;
                // What was looked at, for the journal: complete when the frame was read.
                if matches!(e, QueryError::NoCable(_)) {
                    response.keypoints = seen.keypoints;
                    response.contour = seen.contour;
                }
            }
        }
        response.timings.total_ns = monotonic_ns().saturating_sub(frame.capture_time_ns);
    }

    fn run(
        &mut self,
        request: &PerceptionRequest,
        frame: &Frame,
        response: &mut PerceptionResponse,
    ) -> Result<(), QueryError> {
        frame.validate(monotonic_ns(), self.max_frame_age_ns)?;
        // Keyframes belong to one episode: a new episode's t' = 0 is not the last one's.
        if self.episode_id != Some(request.episode_id) {
            self.keyframes = KeyframeStore::default();
            self.episode_id = Some(request.episode_id);
        }
        check_request(request, &self.keyframes)?;
        self.keyframes.absorb(request.known_keyframes.as_slice());
        let pixels = &frame.pixels[..];

        // HULK (Sec. IV-B): the normalised frame is SPiDERMan's input too.
        let t = Instant::now();
        self.normaliser.frame(pixels, W, H, &mut self.frame_input);
        let keypoints = self
            .models
            .hulk(&self.frame_input, |logits| {
                let mut out = [Ok(crate::decode::Peak {
                    x: 0.0,
                    y: 0.0,
                    confidence: 0.0,
                }); 4];
                for (k, o) in out.iter_mut().enumerate() {
                    *o =
                        decode_heatmap(&logits[k * W * H..(k + 1) * W * H], H, W, HULK_DECODE_STEP);
                }
                out
            })
            .map_err(model_failure)?;
        for (k, peak) in keypoints.iter().enumerate() {
            let peak = peak.map_err(|NotFinite| QueryError::ModelOutputInvalid("HULK"))?;
            response.keypoints[k].point = PixelPoint::new(peak.x as f32, peak.y as f32);
            response.keypoints[k].confidence = peak.confidence as f32;
        }
        self.finish_stage(Stage::Hulk, t, response);

        // Contour analysis (Sec. V-B), before LOKI: Re-Pose and Wedged Recovery grasp contour points.
        let t = Instant::now();
        response.contour = self
            .contour
            .analyse(
                pixels,
                FRAME_WIDTH,
                FRAME_HEIGHT,
                request.gripper_left_px,
                request.gripper_right_px,
            )
            .map_err(|e| QueryError::Internal(format!("contour analysis: {e}")))?;
        // The cable's principal axis at HULK's points: the analytic grasps of the policies
        // without LOKI.
        for k in response.keypoints.iter_mut() {
            if let Some(a) = self.contour.cable_axis_deg(k.point) {
                k.axis_deg = a;
                k.axis_valid = 1;
            }
        }
        self.finish_stage(Stage::Contour, t, response);
        // Nothing to act on: no LOKI or SPiDERMan, and an answer the planner cannot move on.
        cable_in_view(&response.keypoints, &response.contour, self.presence)
            .map_err(QueryError::NoCable)?;

        // LOKI (Sec. V-A): every requested point's crop in one batch.
        if request.refine_mask != 0 {
            let t = Instant::now();
            self.refine(request, pixels, response)?;
            self.finish_stage(Stage::Loki, t, response);
        }

        // SPiDERMan (Eq. 3, Eq. 4): score this frame once; comparisons use cached scores.
        let t = Instant::now();
        let score = self
            .models
            .spiderman(&self.frame_input, 1, |s| s[0])
            .map_err(model_failure)?;
        if !score.is_finite() {
            return Err(QueryError::ModelOutputInvalid("SPiDERMan"));
        }
        for c in request.comparisons.iter() {
            let first = self.score_of(c.first, score)?;
            let second = self.score_of(c.second, score)?;
            let p = density_probability(first, second);
            // Cannot overflow: checked against the same capacity in check_request.
            let _ = response.density.push(DensityResult {
                comparison: *c,
                probability_first_denser: p as f32,
                first_denser: (p > self.density_threshold) as u32,
            });
        }
        let mut descriptor = DensityDescriptor {
            keyframe: if request.store_keyframe == 1 {
                request.store_as_keyframe
            } else {
                0
            },
            valid: 1,
            frame_seq: frame.seq,
            ..Default::default()
        };
        descriptor.values[0] = score;
        response.descriptor = descriptor;
        if request.store_keyframe == 1 {
            self.keyframes.insert(descriptor);
        }
        self.finish_stage(Stage::Density, t, response);
        response.status = PerceptionStatus::Ok.code();
        Ok(())
    }

    fn refine(
        &mut self,
        request: &PerceptionRequest,
        pixels: &[u8],
        response: &mut PerceptionResponse,
    ) -> Result<(), QueryError> {
        let mut asked: heapless::Vec<(KeypointKind, PixelPoint, [usize; 2]), MAX_REFINEMENTS> =
            heapless::Vec::new();
        for &kind in KeypointKind::ALL {
            if !request.wants_refinement(kind) {
                continue;
            }
            let c = &response.contour;
            let coarse = match kind {
                KeypointKind::Left
                | KeypointKind::Right
                | KeypointKind::Pull
                | KeypointKind::Hold => response.keypoints[kind.code() as usize].point,
                // No cable contour: nothing to refine; `contour.found` tells the planner.
                _ if c.found == 0 => continue,
                KeypointKind::Centre => c.centre,
                KeypointKind::FarLeft => c.far_left,
                KeypointKind::FarRight => c.far_right,
            };
            let origin = crop_origin(coarse, W, H);
            let n = asked.len();
            let size = 3 * CROP_PX * CROP_PX;
            self.normaliser.crop(
                pixels,
                W,
                origin,
                &mut self.crop_input[n * size..(n + 1) * size],
            );
            // Cannot fail: seven kinds, eight slots.
            let _ = asked.push((kind, coarse, origin));
        }
        if asked.is_empty() {
            return Ok(());
        }
        let n = asked.len();
        let decoded = self
            .models
            .loki(
                &self.crop_input[..n * 3 * CROP_PX * CROP_PX],
                n,
                |angles, heatmaps| {
                    let mut out: heapless::Vec<
                        Result<(f64, crate::decode::Peak), NotFinite>,
                        MAX_REFINEMENTS,
                    > = heapless::Vec::new();
                    for i in 0..n {
                        let plane = CROP_PX * CROP_PX;
                        let r = decode_angle(angles[2 * i], angles[2 * i + 1]).and_then(|a| {
                            decode_heatmap(
                                &heatmaps[i * plane..(i + 1) * plane],
                                CROP_PX,
                                CROP_PX,
                                LOKI_DECODE_STEP,
                            )
                            .map(|p| (a, p))
                        });
                        let _ = out.push(r);
                    }
                    out
                },
            )
            .map_err(model_failure)?;
        for ((kind, coarse, origin), r) in asked.iter().zip(decoded.iter()) {
            let (angle, peak) = r.map_err(|NotFinite| QueryError::ModelOutputInvalid("LOKI"))?;
            // The crop is fed unscaled (60 px in, 60 px out), so gamma is 1 here: crop pixels
            // are frame pixels.
            let refined_x = origin[0] as f64 + peak.x;
            let refined_y = origin[1] as f64 + peak.y;
            let _ = response.refinements.push(Refinement {
                kind: kind.code(),
                coarse: *coarse,
                offset: PixelPoint::new(
                    (refined_x - coarse.x as f64) as f32,
                    (refined_y - coarse.y as f64) as f32,
                ),
                angle_deg: angle as f32,
                confidence: peak.confidence as f32,
            });
        }
        Ok(())
    }

    fn score_of(&self, image: ImageRef, current: f32) -> Result<f32, QueryError> {
        match ImageRefKind::try_from(image.kind) {
            Ok(ImageRefKind::Current) => Ok(current),
            Ok(ImageRefKind::Reference) => Ok(self.reference_score),
            Ok(ImageRefKind::Keyframe) => self
                .keyframes
                .get(image.keyframe)
                .map(|d| d.values[0])
                .ok_or(QueryError::UnknownKeyframe(image.keyframe)),
            Err(e) => Err(QueryError::BadRequest(e.to_string())),
        }
    }

    fn finish_stage(&mut self, stage: Stage, started: Instant, response: &mut PerceptionResponse) {
        let ns = started.elapsed().as_nanos() as u64;
        let i = stage.code() as usize;
        response.timings.stage_ns[i] = ns;
        if ns > self.budgets_ns[i] {
            response.timings.over_budget_mask |= 1 << i;
            self.stats.over_budget[i] += 1;
        }
    }
}

/// Everything about the request that can be checked before any model runs, against the
/// keyframes stored so far (public so that it can be fuzzed on its own: `tests/fuzz_decoders.rs`).
pub fn check_request(r: &PerceptionRequest, keyframes: &KeyframeStore) -> Result<(), QueryError> {
    let bad = |m: String| Err(QueryError::BadRequest(m));
    if r.comparisons.length_is_corrupt() || r.known_keyframes.length_is_corrupt() {
        return bad("a list length exceeds its capacity".into());
    }
    if r.refine_mask & !KNOWN_KEYPOINTS_MASK != 0 {
        return bad(format!(
            "refine mask {:#x} names unknown keypoints",
            r.refine_mask
        ));
    }
    if r.store_keyframe > 1 {
        return bad(format!(
            "store_keyframe is {}, must be 0 or 1",
            r.store_keyframe
        ));
    }
    if !(r.gripper_left_px.is_finite() && r.gripper_right_px.is_finite()) {
        return bad("gripper jaw pixels hold NaN or infinity".into());
    }
    for c in r.comparisons.iter() {
        for side in [c.first, c.second] {
            match ImageRefKind::try_from(side.kind) {
                Err(e) => return bad(e.to_string()),
                Ok(ImageRefKind::Keyframe) => {
                    let known = keyframes.get(side.keyframe).is_some()
                        || r.known_keyframes
                            .iter()
                            .any(|d| d.valid == 1 && d.keyframe == side.keyframe);
                    if !known {
                        return Err(QueryError::UnknownKeyframe(side.keyframe));
                    }
                }
                Ok(_) => {}
            }
        }
    }
    Ok(())
}

fn model_failure(e: ModelError) -> QueryError {
    QueryError::Internal(e.to_string())
}

/// A response that carries only `status` and what went wrong.
pub fn error_response(request_id: u64, error: &QueryError) -> PerceptionResponse {
    PerceptionResponse {
        request_id,
        status: error.status().code(),
        error: FixedStr::truncated(&error.to_string()),
        ..Default::default()
    }
}

/// An 8-bit PNG as interleaved RGB 640 x 480.
pub fn read_rgb_png(path: &Path) -> Result<Vec<u8>, String> {
    use opencv::core::{Mat, MatTraitConst, MatTraitConstManual};
    use opencv::{imgcodecs, imgproc};
    if !path.is_file() {
        return Err("file does not exist".into());
    }
    let bgr = imgcodecs::imread(path, imgcodecs::IMREAD_COLOR).map_err(|e| e.to_string())?;
    if bgr.empty() {
        return Err("not a readable image".into());
    }
    if bgr.cols() as usize != W || bgr.rows() as usize != H {
        return Err(format!("{}x{}, expected {W}x{H}", bgr.cols(), bgr.rows()));
    }
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB).map_err(|e| e.to_string())?;
    let bytes = rgb.data_bytes().map_err(|e| e.to_string())?;
    Ok(bytes.to_vec())
}
