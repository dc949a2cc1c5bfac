//! Bus messages as Foxglove messages: pure functions, no IO and no clock. Times are unix
//! nanoseconds, already converted by the caller ([`crate::recorder::UnixClock`]).

use bus::messages::{
    ArmCommand, ArmState, ArmStatus, CableState, FRAME_BYTES, FRAME_HEIGHT, FRAME_WIDTH, FaultKind,
    Frame, KeypointKind, PerceptionAnswer, PerceptionStatus, PrimitiveKind, PsmState,
};
use calibration::Calibration;
use foxglove::messages::{
    Color, CompressedImage, FrameTransform, FrameTransforms, ImageAnnotations, Log, Point2,
    PointsAnnotation, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextAnnotation,
    Timestamp, Vector3, log, points_annotation,
};
use serde_json::{Value, json};
use stack_config::PngLevel;

/// The frame every pose and the cable are given in (the table frame of the configuration).
pub const TABLE_FRAME: &str = "table";
/// The camera's frame, for images and their annotations.
pub const CAMERA_FRAME: &str = "camera";
/// The tool tips' frames, PSM1 then PSM2.
pub const TIP_FRAMES: [&str; 2] = ["psm1_tip", "psm2_tip"];

/// Why a frame could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("frame {seq}: {why}")]
    Layout { seq: u64, why: String },
    #[error("frame {seq}: PNG encoding: {why}")]
    Png { seq: u64, why: String },
}

/// A foxglove timestamp of unix nanoseconds (saturating at u32 seconds, in year 2106).
pub fn timestamp(unix_ns: u64) -> Timestamp {
    let sec = (unix_ns / 1_000_000_000).min(u32::MAX as u64) as u32;
    Timestamp::new(sec, (unix_ns % 1_000_000_000) as u32)
}

/// The frame's pixels as PNG (lossless: a replay gives perception the very pixels it saw).
/// A frame whose header does not describe 640x480 RGB8 is refused, not guessed at.
pub fn png_of(frame: &Frame, level: PngLevel) -> Result<Vec<u8>, EncodeError> {
    frame.validate_layout().map_err(|e| EncodeError::Layout {
        seq: frame.seq,
        why: e.to_string(),
    })?;
    png_of_pixels(frame.seq, &frame.pixels, level)
}

/// 640x480 RGB8 pixels as PNG.
pub fn png_of_pixels(seq: u64, pixels: &[u8], level: PngLevel) -> Result<Vec<u8>, EncodeError> {
    if pixels.len() != FRAME_BYTES {
        return Err(EncodeError::Layout {
            seq,
            why: format!("{} pixel bytes, expected {FRAME_BYTES}", pixels.len()),
        });
    }
    let png_err = |e: png::EncodingError| EncodeError::Png {
        seq,
        why: e.to_string(),
    };
    let mut out = Vec::with_capacity(FRAME_BYTES / 3);
    {
        let mut encoder = png::Encoder::new(&mut out, FRAME_WIDTH, FRAME_HEIGHT);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(match level {
            PngLevel::Fast => png::Compression::Fast,
            PngLevel::Default => png::Compression::Default,
            PngLevel::Best => png::Compression::Best,
        });
        let mut writer = encoder.write_header().map_err(png_err)?;
        writer.write_image_data(pixels).map_err(png_err)?;
    }
    Ok(out)
}

pub fn compressed_image(png: Vec<u8>, unix_ns: u64) -> CompressedImage {
    CompressedImage {
        timestamp: Some(timestamp(unix_ns)),
        frame_id: CAMERA_FRAME.to_string(),
        data: png.into(),
        format: "png".to_string(),
    }
}

fn color(r: f64, g: f64, b: f64) -> Color {
    Color { r, g, b, a: 1.0 }
}

/// HULK's keypoints in the colours of the report's figures.
fn keypoint_color(kind: KeypointKind) -> Color {
    match kind {
        KeypointKind::Left => color(0.2, 0.6, 1.0),
        KeypointKind::Right => color(1.0, 0.5, 0.1),
        KeypointKind::Pull => color(0.1, 0.9, 0.2),
        KeypointKind::Hold => color(1.0, 0.1, 0.1),
        _ => color(0.9, 0.9, 0.2),
    }
}

fn point(x: f32, y: f32) -> Point2 {
    Point2 {
        x: x as f64,
        y: y as f64,
    }
}

fn text(at: Point2, words: String, c: Color, unix_ns: u64) -> TextAnnotation {
    TextAnnotation {
        timestamp: Some(timestamp(unix_ns)),
        position: Some(at),
        text: words,
        font_size: 12.0,
        text_color: Some(c),
        background_color: Some(Color {
            r: 0.0,
            g: 0.0,
            b: 0.0,
            a: 0.5,
        }),
        metadata: vec![],
    }
}

fn points(
    kind: points_annotation::Type,
    pts: Vec<Point2>,
    c: Color,
    unix_ns: u64,
) -> PointsAnnotation {
    PointsAnnotation {
        timestamp: Some(timestamp(unix_ns)),
        r#type: kind as i32,
        points: pts,
        outline_color: Some(c),
        outline_colors: vec![],
        fill_color: Some(c),
        thickness: 3.0,
        metadata: vec![],
    }
}

/// Half the length of the line drawn across a grasp, in pixels.
const GRASP_HALF_PX: f64 = 12.0;

/// What perception said about a frame, drawn on it: HULK's keypoints (named), LOKI's refined
/// grasps (a line across the grasp at its angle), the contour's points, and the status when
/// the query was refused. Stamped with the frame's capture time, so it lies on that frame.
pub fn perception_annotations(answer: &PerceptionAnswer, frame_unix_ns: u64) -> ImageAnnotations {
    let r = &answer.response;
    let t = frame_unix_ns;
    let mut out = ImageAnnotations {
        timestamp: Some(timestamp(t)),
        ..Default::default()
    };
    if r.status != PerceptionStatus::Ok.code() {
        out.texts.push(text(
            Point2 { x: 8.0, y: 20.0 },
            format!("query {}: refused ({})", r.request_id, r.error.as_str()),
            color(1.0, 0.3, 0.3),
            t,
        ));
        return out;
    }
    for (code, k) in r.keypoints.iter().enumerate() {
        let Ok(kind) = KeypointKind::try_from(code as u32) else {
            continue;
        };
        if !(k.point.x.is_finite() && k.point.y.is_finite()) {
            continue;
        }
        let c = keypoint_color(kind);
        let at = point(k.point.x, k.point.y);
        out.points
            .push(points(points_annotation::Type::Points, vec![at], c, t));
        out.texts.push(text(
            Point2 {
                x: at.x + 6.0,
                y: at.y - 6.0,
            },
            format!("{kind:?} {:.2}", k.confidence),
            c,
            t,
        ));
    }
    for g in r.refinements.as_slice() {
        let x = (g.coarse.x + g.offset.x) as f64;
        let y = (g.coarse.y + g.offset.y) as f64;
        let a = (g.angle_deg as f64).to_radians();
        if !(x.is_finite() && y.is_finite() && a.is_finite()) {
            continue;
        }
        let (dx, dy) = (GRASP_HALF_PX * a.cos(), -GRASP_HALF_PX * a.sin());
        out.points.push(points(
            points_annotation::Type::LineList,
            vec![
                Point2 {
                    x: x - dx,
                    y: y - dy,
                },
                Point2 {
                    x: x + dx,
                    y: y + dy,
                },
            ],
            color(1.0, 1.0, 1.0),
            t,
        ));
    }
    let c = &r.contour;
    if c.found == 1 {
        let pts = [c.centre, c.far_left, c.far_right]
            .iter()
            .filter(|p| p.x.is_finite() && p.y.is_finite())
            .map(|p| point(p.x, p.y))
            .collect();
        out.points.push(points(
            points_annotation::Type::Points,
            pts,
            color(0.9, 0.9, 0.2),
            t,
        ));
    }
    out
}

/// The planner's command drawn on the frame it was based on: each grasp point, and the pull
/// (the move by dx, dy) as an arrow-like line, through the camera calibration.
pub fn command_annotations(
    command: &ArmCommand,
    calibration: &Calibration,
    frame_unix_ns: u64,
) -> ImageAnnotations {
    let t = frame_unix_ns;
    let mut out = ImageAnnotations {
        timestamp: Some(timestamp(t)),
        ..Default::default()
    };
    for (side, a) in command.actions.iter().enumerate() {
        if a.active == 0 {
            continue;
        }
        let Some(from) = calibration.table_to_pixel(a.x_m, a.y_m) else {
            continue;
        };
        let Some(to) = calibration.table_to_pixel(a.x_m + a.dx_m, a.y_m + a.dy_m) else {
            continue;
        };
        let c = if side == 0 {
            color(0.2, 0.6, 1.0)
        } else {
            color(1.0, 0.5, 0.1)
        };
        let from = Point2 {
            x: from[0],
            y: from[1],
        };
        let to = Point2 { x: to[0], y: to[1] };
        out.points.push(points(
            points_annotation::Type::LineStrip,
            vec![from, to],
            c,
            t,
        ));
        out.texts.push(text(
            Point2 {
                x: from.x + 6.0,
                y: from.y + 14.0,
            },
            format!(
                "{} {}",
                ["PSM1", "PSM2"][side],
                if a.grasp != 0 { "grasp" } else { "move" }
            ),
            c,
            t,
        ));
    }
    out
}

/// A rotation matrix (row major) as a unit quaternion; the identity for one that is not finite.
fn quaternion(r: &[f64; 9]) -> Quaternion {
    if !r.iter().all(|v| v.is_finite()) {
        return Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        };
    }
    // Closed form (not nalgebra's iterative `from_matrix`): this runs at the arm state's 100 Hz.
    let m = nalgebra::Matrix3::from_row_slice(r);
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(m),
    );
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

/// The two tool tips in the table frame, from the arm's forward kinematics.
pub fn tool_transforms(state: &ArmState, unix_ns: u64) -> FrameTransforms {
    let transforms = state
        .arms
        .iter()
        .zip(TIP_FRAMES)
        .filter(|(psm, _)| psm.valid == 1)
        .map(|(psm, child)| FrameTransform {
            timestamp: Some(timestamp(unix_ns)),
            parent_frame_id: TABLE_FRAME.to_string(),
            child_frame_id: child.to_string(),
            translation: Some(Vector3 {
                x: psm.tip_position_m[0],
                y: psm.tip_position_m[1],
                z: psm.tip_position_m[2],
            }),
            rotation: Some(quaternion(&psm.tip_rotation)),
        })
        .collect();
    FrameTransforms { transforms }
}

/// The simulated cable as spheres, one per node, in the table frame; a held node is red.
pub fn cable_scene(cable: &CableState, unix_ns: u64) -> SceneUpdate {
    let d = 2.0 * cable.radius_m as f64;
    let held = |i: usize| cable.held_by.iter().any(|&h| h >= 0 && h as usize == i);
    let spheres = cable
        .nodes
        .as_slice()
        .iter()
        .enumerate()
        .filter(|(_, n)| n.position.iter().all(|v| v.is_finite()))
        .map(|(i, n)| SpherePrimitive {
            pose: Some(Pose {
                position: Some(Vector3 {
                    x: n.position[0] as f64,
                    y: n.position[1] as f64,
                    z: n.position[2] as f64,
                }),
                orientation: Some(Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            }),
            size: Some(Vector3 { x: d, y: d, z: d }),
            color: Some(if held(i) {
                color(0.9, 0.1, 0.1)
            } else {
                color(0.95, 0.95, 0.9)
            }),
        })
        .collect();
    SceneUpdate {
        deletions: vec![],
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(unix_ns)),
            frame_id: TABLE_FRAME.to_string(),
            id: "cable".to_string(),
            frame_locked: false,
            spheres,
            ..Default::default()
        }],
    }
}

fn name_of<T: std::fmt::Debug>(code: u32, decoded: Result<T, bus::messages::UnknownCode>) -> Value {
    match decoded {
        Ok(v) => json!(format!("{v:?}")),
        Err(_) => json!(format!("unknown ({code})")),
    }
}

fn psm_json(psm: &PsmState) -> Value {
    json!({
        "valid": psm.valid == 1,
        "measured_ns": psm.measured_ns,
        "joints": psm.joints,
        "jaw_rad": psm.jaw_rad,
        "setpoint": psm.setpoint,
        "jaw_setpoint_rad": psm.jaw_setpoint_rad,
        "tip_position_m": psm.tip_position_m,
    })
}

/// The arm's state: both PSMs' joints (measured and setpoint), what the arm does, and the
/// loop's timing and link counters. A NaN becomes null (JSON has none).
pub fn arm_state_json(s: &ArmState) -> Value {
    let lateness_us_max = s.timing.max_lateness_ns as f64 / 1e3;
    json!({
        "seq": s.seq,
        "time_ns": s.time_ns,
        "boot_ns": s.boot_ns,
        "psm1": psm_json(&s.arms[0]),
        "psm2": psm_json(&s.arms[1]),
        "command_id": s.command_id,
        "primitive": name_of(s.primitive, PrimitiveKind::try_from(s.primitive)),
        "phase": s.phase,
        "status": name_of(s.status, ArmStatus::try_from(s.status)),
        "fault_kind": name_of(s.fault_kind, FaultKind::try_from(s.fault_kind)),
        "fault_reason": s.fault_reason.as_str(),
        "timing": {
            "ticks": s.timing.ticks,
            "missed_deadlines": s.timing.missed_deadlines,
            "max_lateness_us": lateness_us_max,
            "lateness_histogram_us": s.timing.lateness_histogram_us,
        },
        "link": {
            "datagrams_received": s.link.datagrams_received,
            "from_unknown": s.link.from_unknown,
            "implausible": s.link.implausible,
            "malformed": s.link.malformed,
            "commands_sent": s.link.commands_sent,
            "send_errors": s.link.send_errors,
        },
    })
}

pub fn arm_command_json(c: &ArmCommand) -> Value {
    let actions: Vec<Value> = c
        .actions
        .iter()
        .map(|a| {
            json!({
                "active": a.active != 0,
                "x_m": a.x_m, "y_m": a.y_m, "theta_rad": a.theta_rad,
                "dx_m": a.dx_m, "dy_m": a.dy_m, "dtheta_rad": a.dtheta_rad,
                "grasp": a.grasp != 0,
            })
        })
        .collect();
    json!({
        "command_id": c.command_id,
        "episode_id": c.episode_id,
        "issued_ns": c.issued_ns,
        "primitive": name_of(c.primitive, PrimitiveKind::try_from(c.primitive)),
        "based_on_frame_seq": c.based_on_frame_seq,
        "psm1": actions[0],
        "psm2": actions[1],
    })
}

/// What perception answered, in numbers (the annotations draw the same).
pub fn perception_json(a: &PerceptionAnswer) -> Value {
    let r = &a.response;
    let keypoints: Vec<Value> = r
        .keypoints
        .iter()
        .enumerate()
        .map(|(code, k)| {
            json!({
                "kind": name_of(code as u32, KeypointKind::try_from(code as u32)),
                "x": k.point.x, "y": k.point.y, "confidence": k.confidence,
            })
        })
        .collect();
    let refinements: Vec<Value> = r
        .refinements
        .as_slice()
        .iter()
        .map(|g| {
            json!({
                "kind": name_of(g.kind, KeypointKind::try_from(g.kind)),
                "x": g.coarse.x + g.offset.x, "y": g.coarse.y + g.offset.y,
                "angle_deg": g.angle_deg, "confidence": g.confidence,
            })
        })
        .collect();
    let density: Vec<Value> = r
        .density
        .as_slice()
        .iter()
        .map(|d| json!({"p_first_denser": d.probability_first_denser, "first_denser": d.first_denser == 1}))
        .collect();
    json!({
        "request_id": r.request_id,
        "episode_id": a.request.episode_id,
        "refine_mask": a.request.refine_mask,
        "status": name_of(r.status, PerceptionStatus::try_from(r.status)),
        "error": r.error.as_str(),
        "frame_seq": r.frame_seq,
        "frame_capture_ns": r.frame_capture_ns,
        "keypoints": keypoints,
        "refinements": refinements,
        "contour_found": r.contour.found == 1,
        "wedged": [r.contour.wedged_left == 1, r.contour.wedged_right == 1],
        "leaving_workspace": r.contour.leaving_workspace == 1,
        "density": density,
        "stage_ms": r.timings.stage_ns.map(|ns| ns as f64 / 1e6),
        "total_ms": r.timings.total_ns as f64 / 1e6,
    })
}

/// The planner's decision, as one line of its log: the primitive it chose and where.
pub fn decision_log(c: &ArmCommand, unix_ns: u64) -> Log {
    let primitive = name_of(c.primitive, PrimitiveKind::try_from(c.primitive));
    let mut words = format!(
        "command {}: {} (frame {})",
        c.command_id,
        primitive.as_str().unwrap_or("?"),
        c.based_on_frame_seq
    );
    for (side, a) in c.actions.iter().enumerate() {
        if a.active != 0 {
            words.push_str(&format!(
                "; {} {} at ({:.3}, {:.3}) m, {:.0} deg, move ({:.3}, {:.3}) m",
                ["PSM1", "PSM2"][side],
                if a.grasp != 0 { "grasp" } else { "go" },
                a.x_m,
                a.y_m,
                a.theta_rad.to_degrees(),
                a.dx_m,
                a.dy_m
            ));
        }
    }
    Log {
        timestamp: Some(timestamp(unix_ns)),
        level: log::Level::Info as i32,
        message: words,
        name: "planner_proc".to_string(),
        file: String::new(),
        line: 0,
    }
}

/// The JSON Schemas of the JSON channels (Foxglove reads field names and types from them).
pub mod schemas {
    pub const ARM_STATE: &str = r##"{"title":"untangle.ArmState","type":"object","properties":{"seq":{"type":"integer"},"time_ns":{"type":"integer"},"boot_ns":{"type":"integer"},"psm1":{"$ref":"#/$defs/psm"},"psm2":{"$ref":"#/$defs/psm"},"command_id":{"type":"integer"},"primitive":{"type":"string"},"phase":{"type":"integer"},"status":{"type":"string"},"fault_kind":{"type":"string"},"fault_reason":{"type":"string"},"timing":{"type":"object","properties":{"ticks":{"type":"integer"},"missed_deadlines":{"type":"integer"},"max_lateness_us":{"type":"number"},"lateness_histogram_us":{"type":"array","items":{"type":"integer"}}}},"link":{"type":"object","properties":{"datagrams_received":{"type":"integer"},"from_unknown":{"type":"integer"},"implausible":{"type":"integer"},"malformed":{"type":"integer"},"commands_sent":{"type":"integer"},"send_errors":{"type":"integer"}}}},"$defs":{"psm":{"type":"object","properties":{"valid":{"type":"boolean"},"measured_ns":{"type":"integer"},"joints":{"type":"array","items":{"type":["number","null"]}},"jaw_rad":{"type":["number","null"]},"setpoint":{"type":"array","items":{"type":["number","null"]}},"jaw_setpoint_rad":{"type":["number","null"]},"tip_position_m":{"type":"array","items":{"type":["number","null"]}}}}}}"##;
    pub const ARM_COMMAND: &str = r##"{"title":"untangle.ArmCommand","type":"object","properties":{"command_id":{"type":"integer"},"episode_id":{"type":"integer"},"issued_ns":{"type":"integer"},"primitive":{"type":"string"},"based_on_frame_seq":{"type":"integer"},"psm1":{"$ref":"#/$defs/action"},"psm2":{"$ref":"#/$defs/action"}},"$defs":{"action":{"type":"object","properties":{"active":{"type":"boolean"},"x_m":{"type":["number","null"]},"y_m":{"type":["number","null"]},"theta_rad":{"type":["number","null"]},"dx_m":{"type":["number","null"]},"dy_m":{"type":["number","null"]},"dtheta_rad":{"type":["number","null"]},"grasp":{"type":"boolean"}}}}}"##;
    pub const PERCEPTION: &str = r##"{"title":"untangle.PerceptionAnswer","type":"object","properties":{"request_id":{"type":"integer"},"episode_id":{"type":"integer"},"refine_mask":{"type":"integer"},"status":{"type":"string"},"error":{"type":"string"},"frame_seq":{"type":"integer"},"frame_capture_ns":{"type":"integer"},"keypoints":{"type":"array","items":{"type":"object","properties":{"kind":{"type":"string"},"x":{"type":["number","null"]},"y":{"type":["number","null"]},"confidence":{"type":["number","null"]}}}},"refinements":{"type":"array","items":{"type":"object","properties":{"kind":{"type":"string"},"x":{"type":["number","null"]},"y":{"type":["number","null"]},"angle_deg":{"type":["number","null"]},"confidence":{"type":["number","null"]}}}},"contour_found":{"type":"boolean"},"wedged":{"type":"array","items":{"type":"boolean"}},"leaving_workspace":{"type":"boolean"},"density":{"type":"array","items":{"type":"object","properties":{"p_first_denser":{"type":["number","null"]},"first_denser":{"type":"boolean"}}}},"stage_ms":{"type":"array","items":{"type":"number"}},"total_ms":{"type":"number"}}}"##;
    pub const RECORD_STATS: &str = r##"{"title":"untangle.RecordStats","type":"object","properties":{"streams":{"type":"object","additionalProperties":{"type":"object","properties":{"received":{"type":"integer"},"dropped":{"type":"integer"},"thinned":{"type":"integer"},"written":{"type":"integer"},"publisher_restarts":{"type":"integer"},"first_seq":{"type":["integer","null"]},"last_seq":{"type":["integer","null"]}}}},"perceived_written":{"type":"integer"},"perceived_frames_missed":{"type":"integer"},"encode_errors":{"type":"integer"}}}"##;
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::messages::{Keypoint, PixelPoint};

    fn frame_with(seq: u64) -> Box<Frame> {
        let mut f = Frame::boxed_blank();
        f.set_header(seq, 1, bus::messages::FrameOrigin::Simulated);
        for (i, p) in f.pixels.iter_mut().enumerate() {
            *p = (i % 251) as u8;
        }
        f
    }

    #[test]
    fn a_frame_round_trips_through_png_exactly() {
        let f = frame_with(3);
        let png = png_of(&f, PngLevel::Fast).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (FRAME_WIDTH, FRAME_HEIGHT));
        assert_eq!(&buf[..info.buffer_size()], &f.pixels[..]);
    }

    #[test]
    fn a_frame_of_another_size_is_refused_not_guessed_at() {
        let mut f = frame_with(4);
        f.width = 320;
        assert!(matches!(
            png_of(&f, PngLevel::Fast),
            Err(EncodeError::Layout { seq: 4, .. })
        ));
    }

    #[test]
    fn keypoints_are_drawn_where_perception_put_them_and_nan_is_left_out() {
        let mut a = PerceptionAnswer::default();
        a.response.status = PerceptionStatus::Ok.code();
        a.response.keypoints[0] = Keypoint {
            point: PixelPoint::new(100.0, 50.0),
            confidence: 0.9,
            ..Default::default()
        };
        a.response.keypoints[1].point = PixelPoint::new(f32::NAN, 1.0);
        let ann = perception_annotations(&a, 5_000_000_123);
        let drawn: Vec<_> = ann.points.iter().flat_map(|p| p.points.clone()).collect();
        assert!(drawn.contains(&Point2 { x: 100.0, y: 50.0 }));
        assert!(drawn.iter().all(|p| p.x.is_finite() && p.y.is_finite()));
        assert_eq!(ann.timestamp, Some(Timestamp::new(5, 123)));
    }

    #[test]
    fn a_refused_query_is_said_on_the_frame() {
        let mut a = PerceptionAnswer::default();
        a.response.status = PerceptionStatus::NoFrame.code();
        a.response.error = bus::fixed::FixedStr::truncated("no frame");
        let ann = perception_annotations(&a, 0);
        assert!(ann.points.is_empty());
        assert!(ann.texts[0].text.contains("no frame"));
    }

    #[test]
    fn the_tool_pose_rotation_is_the_matrix_as_a_unit_quaternion() {
        let mut s = ArmState::default();
        s.arms[0].valid = 1;
        s.arms[0].tip_position_m = [0.1, 0.2, 0.3];
        // 90 degrees about z.
        s.arms[0].tip_rotation = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let tf = tool_transforms(&s, 0);
        assert_eq!(tf.transforms.len(), 1, "an invalid arm gets no pose");
        let q = tf.transforms[0].rotation.unwrap();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q.z - h).abs() < 1e-9 && (q.w - h).abs() < 1e-9, "{q:?}");
        assert_eq!(tf.transforms[0].child_frame_id, "psm1_tip");
    }

    /// The keys of `value` that `schema` does not declare (through `properties`,
    /// `additionalProperties`, array `items` and `$ref`s into the root's `$defs`).
    fn undeclared(value: &Value, schema: &Value, root: &Value, at: &str, out: &mut Vec<String>) {
        let schema = match schema["$ref"].as_str() {
            Some(r) => &root["$defs"][r.trim_start_matches("#/$defs/")],
            None => schema,
        };
        match value {
            Value::Object(fields) => {
                for (key, v) in fields {
                    let declared = schema["properties"]
                        .get(key)
                        .or_else(|| schema.get("additionalProperties").filter(|a| a.is_object()));
                    match declared {
                        Some(s) => undeclared(v, s, root, &format!("{at}.{key}"), out),
                        None => out.push(format!("{at}.{key}")),
                    }
                }
            }
            Value::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    match schema.get("items") {
                        Some(s) => undeclared(v, s, root, &format!("{at}[{i}]"), out),
                        None => out.push(format!("{at}[{i}]")),
                    }
                }
            }
            _ => {}
        }
    }

    /// Foxglove takes a JSON channel's fields from its schema: a field the schema leaves out
    /// is missing from its plots' and panels' pickers.
    #[test]
    fn every_field_written_is_in_its_channels_schema() {
        let mut answer = PerceptionAnswer::default();
        answer.response.status = PerceptionStatus::Ok.code();
        let written = [
            (
                "arm state",
                arm_state_json(&ArmState::default()),
                schemas::ARM_STATE,
            ),
            (
                "arm command",
                arm_command_json(&ArmCommand::default()),
                schemas::ARM_COMMAND,
            ),
            ("perception", perception_json(&answer), schemas::PERCEPTION),
            (
                "record stats",
                crate::recorder::RecordStats::default().to_json(),
                schemas::RECORD_STATS,
            ),
        ];
        for (what, value, schema) in written {
            let schema: Value = serde_json::from_str(schema).expect("a JSON schema is JSON");
            let mut missing = vec![];
            undeclared(&value, &schema, &schema, "", &mut missing);
            assert!(missing.is_empty(), "{what}: not in its schema: {missing:?}");
        }
    }

    #[test]
    fn json_carries_nan_as_null_and_unknown_codes_by_number() {
        let mut s = ArmState::default();
        s.arms[0].joints[2] = f64::NAN;
        s.status = 99;
        let v = arm_state_json(&s);
        assert!(v["psm1"]["joints"][2].is_null());
        assert_eq!(v["status"], "unknown (99)");
        for schema in [
            schemas::ARM_STATE,
            schemas::ARM_COMMAND,
            schemas::PERCEPTION,
            schemas::RECORD_STATS,
        ] {
            serde_json::from_str::<Value>(schema).expect("a JSON schema is JSON");
        }
    }
}
