//! The report's figures, drawn with OpenCV: each step's frame annotated like the paper's
//! Fig. 1 (`figures/step_NNN.png`) and the contact sheet of the episode (`figures/episode.png`).
//! A frame that was not saved, is absent or does not decode gets a blank canvas and a note.
//!
//! Geometry conventions are the journal's: frame pixels, x right, y down; `angle_deg` is the
//! jaw closing direction (cos a, sin a) in those axes, as LOKI and the dataset generator define it.

use std::collections::BTreeMap;
use std::path::Path;

use journal::ArmRecord;
use opencv::core::{self, Mat, Point, Rect, Scalar, Size, Vector};
use opencv::imgcodecs;
use opencv::imgproc;
use opencv::prelude::*;

use crate::ReportError;
use crate::episode::{Episode, Frame, Status, Step, is_holding, move_len};

/// The stack's frame size, used for the canvas of a step whose frame is missing.
const FRAME_W: i32 = 640;
const FRAME_H: i32 = 480;
/// Contact sheet tiles.
const TILE_W: i32 = 320;
const TILE_H: i32 = 240;
const SHEET_COLS: usize = 3;

/// Draws every step's figure into `run_dir/figures/` and the contact sheet, noting in
/// `episode` what became of each frame; the number of PNG files written.
pub(crate) fn draw_figures(run_dir: &Path, episode: &mut Episode) -> Result<usize, ReportError> {
    let figures_dir = run_dir.join("figures");
    std::fs::create_dir_all(&figures_dir).map_err(|source| ReportError::Io {
        path: figures_dir.clone(),
        source,
    })?;
    let mut tiles = draw_step_figures(run_dir, &figures_dir, episode)?;
    let mut figures_written = tiles.len();
    if let Some(t) = final_frame_tile(run_dir, episode, tiles.len())? {
        tiles.push(t);
    }
    if tiles.is_empty() {
        episode
            .notes
            .push("no steps and no final frame: no contact sheet".to_string());
    } else {
        let sheet = cv("the contact sheet", contact_sheet(&tiles))?;
        write_png(&figures_dir.join("episode.png"), &sheet)?;
        episode.contact_sheet = true;
        figures_written += 1;
    }
    Ok(figures_written)
}

/// Each step's annotated frame as `figures/step_NNN.png` (a step number journaled twice, by a
/// restarted planner, gets `_2`, `_3`...); their contact-sheet tiles, in order.
fn draw_step_figures(
    run_dir: &Path,
    figures_dir: &Path,
    episode: &mut Episode,
) -> Result<Vec<Mat>, ReportError> {
    let mut tiles = Vec::new();
    let mut used_names = BTreeMap::<String, u32>::new();
    for (index, step) in episode.steps.iter_mut().enumerate() {
        let what = format!("the figure of step {}", step.step);
        let (mut image, frame) = load_frame(run_dir, step.frame_png.as_deref());
        if let Some(note) = frame.note() {
            episode.notes.push(format!(
                "step {}: {note}; figure drawn on a blank canvas",
                step.step
            ));
        }
        step.frame = frame;
        cv(&what, draw_geometry(&mut image, step))?;
        let caption = tile_caption(index, step);
        tiles.push(cv(&what, tile(&image, &caption, step.status()))?);
        cv(
            &what,
            draw_caption(&mut image, &step.caption(), step.status()),
        )?;
        cv(&what, draw_legend(&mut image))?;

        let mut name = format!("step_{:03}", step.step);
        let seen = used_names.entry(name.clone()).or_insert(0);
        *seen += 1;
        if *seen > 1 {
            name = format!("{name}_{seen}");
        }
        let path = figures_dir.join(format!("{name}.png"));
        write_png(&path, &image)?;
        step.figure = Some(format!("figures/{name}.png"));
    }
    Ok(tiles)
}

/// The contact sheet's last tile: the final frame the `End` record names, if it names one.
fn final_frame_tile(
    run_dir: &Path,
    episode: &mut Episode,
    index: usize,
) -> Result<Option<Mat>, ReportError> {
    let Some(end) = &mut episode.end else {
        return Ok(None);
    };
    let Some(rel) = end.frame_png.clone() else {
        return Ok(None);
    };
    let (image, frame) = load_frame(run_dir, Some(&rel));
    if let Some(note) = frame.note() {
        episode.notes.push(format!("final frame: {note}"));
    }
    let caption = format!("{}  final: {}", sheet_letter(index), end.reason);
    let t = cv(
        "the final frame's tile",
        tile(&image, &caption, Status::Final),
    )?;
    end.frame = frame;
    Ok(Some(t))
}

fn cv<T>(what: &str, r: opencv::Result<T>) -> Result<T, ReportError> {
    r.map_err(|source| ReportError::OpenCv {
        what: what.to_string(),
        source,
    })
}

fn write_png(path: &Path, image: &Mat) -> Result<(), ReportError> {
    let what = format!("{} (encoding)", path.display());
    if cv(&what, imgcodecs::imwrite(path, image, &Vector::new()))? {
        Ok(())
    } else {
        Err(ReportError::ImageWrite(path.to_path_buf()))
    }
}

const LEFT_END: (f64, f64, f64) = (255.0, 120.0, 0.0);
const RIGHT_END: (f64, f64, f64) = (255.0, 255.0, 0.0);
const PULL: (f64, f64, f64) = (0.0, 220.0, 0.0);
const HOLD: (f64, f64, f64) = (0.0, 0.0, 255.0);
const LOKI: (f64, f64, f64) = (0.0, 255.0, 255.0);
pub(crate) const ARM_LEFT: (f64, f64, f64) = (0.0, 140.0, 255.0);
const ARM_RIGHT: (f64, f64, f64) = (255.0, 0.0, 255.0);
const CONTOUR: (f64, f64, f64) = (255.0, 255.0, 255.0);

fn bgr(b: u8, g: u8, r: u8) -> Scalar {
    Scalar::new(f64::from(b), f64::from(g), f64::from(r), 0.0)
}

/// The bar under a caption: green done, red failed, grey pending, white the final frame.
fn status_colour(status: Status) -> Scalar {
    match status {
        Status::Done => bgr(0, 200, 0),
        Status::Failed => bgr(0, 0, 255),
        Status::Pending => bgr(128, 128, 128),
        Status::Final => bgr(255, 255, 255),
    }
}

fn colour(c: (f64, f64, f64)) -> Scalar {
    Scalar::new(c.0, c.1, c.2, 0.0)
}

fn black() -> Scalar {
    Scalar::all(0.0)
}

/// A frame pixel as an OpenCV point; `None` for a non-finite coordinate.
fn px(p: [f32; 2]) -> Option<Point> {
    (p[0].is_finite() && p[1].is_finite())
        .then(|| Point::new(p[0].round() as i32, p[1].round() as i32))
}

/// The frame the journal names, as 8-bit BGR, or a blank canvas with what became of it.
fn load_frame(run_dir: &Path, rel: Option<&str>) -> (Mat, Frame) {
    let Some(rel) = rel else {
        return (blank_canvas("no frame saved"), Frame::NotSaved);
    };
    let path = run_dir.join(rel);
    if !path.is_file() {
        return (
            blank_canvas(&format!("frame missing: {rel}")),
            Frame::Missing(rel.into()),
        );
    }
    match imgcodecs::imread(&path, imgcodecs::IMREAD_COLOR) {
        Ok(m) if !m.empty() && m.typ() == core::CV_8UC3 => (m, Frame::Loaded),
        _ => (
            blank_canvas(&format!("frame unreadable: {rel}")),
            Frame::Unreadable(rel.into()),
        ),
    }
}

fn blank_canvas(text: &str) -> Mat {
    let canvas = (|| -> opencv::Result<Mat> {
        let mut m =
            Mat::new_rows_cols_with_default(FRAME_H, FRAME_W, core::CV_8UC3, Scalar::all(48.0))?;
        let lines = wrap(text, FRAME_W - 40, 0.6, 1)?;
        for (i, line) in lines.iter().enumerate() {
            outlined_text(
                &mut m,
                line,
                // Above the legend strip, clear of the geometry drawn over the canvas.
                Point::new(20, FRAME_H - 34 - 24 * (lines.len() - 1 - i) as i32),
                0.6,
                bgr(200, 200, 200),
            )?;
        }
        Ok(m)
    })();
    // Allocating and writing on a fixed-size canvas does not fail; an empty Mat would only
    // surface as an OpenCV error at the drawing that follows.
    canvas.unwrap_or_default()
}

/// Text in `c` over a black outline, legible on a bright cable or the dark table.
fn outlined_text(
    img: &mut Mat,
    text: &str,
    org: Point,
    scale: f64,
    c: Scalar,
) -> opencv::Result<()> {
    let font = imgproc::FONT_HERSHEY_SIMPLEX;
    imgproc::put_text(
        img,
        text,
        org,
        font,
        scale,
        black(),
        3,
        imgproc::LINE_AA,
        false,
    )?;
    imgproc::put_text(img, text, org, font, scale, c, 1, imgproc::LINE_AA, false)
}

/// A small labelled ring at a keypoint.
fn keypoint(img: &mut Mat, p: Point, c: Scalar, label: &str) -> opencv::Result<()> {
    imgproc::circle(img, p, 7, black(), 4, imgproc::LINE_AA, 0)?;
    imgproc::circle(img, p, 7, c, 2, imgproc::LINE_AA, 0)?;
    imgproc::circle(img, p, 2, c, -1, imgproc::LINE_AA, 0)?;
    outlined_text(img, label, p + Point::new(9, -8), 0.4, c)
}

/// HULK's keypoints, LOKI's refinements, the contour's points where used, and the arms.
fn draw_geometry(img: &mut Mat, step: &Step) -> opencv::Result<()> {
    let p = &step.perception;
    const KEYPOINTS: [(&str, (f64, f64, f64)); 4] = [
        ("L", LEFT_END),
        ("R", RIGHT_END),
        ("pull", PULL),
        ("hold", HOLD),
    ];
    for (k, (name, c)) in p.keypoints.iter().zip(KEYPOINTS) {
        if let Some(pt) = px([k[0], k[1]]) {
            keypoint(img, pt, colour(c), &format!("{name} {:.2}", k[2]))?;
        }
    }

    for r in &p.refinements {
        let (Some(a), Some(b)) = (
            px(r.coarse),
            px([r.coarse[0] + r.offset[0], r.coarse[1] + r.offset[1]]),
        ) else {
            continue;
        };
        let c = colour(LOKI);
        imgproc::line(img, a, b, black(), 3, imgproc::LINE_AA, 0)?;
        imgproc::line(img, a, b, c, 1, imgproc::LINE_AA, 0)?;
        imgproc::circle(img, a, 3, c, 1, imgproc::LINE_AA, 0)?;
        imgproc::circle(img, b, 3, c, -1, imgproc::LINE_AA, 0)?;
    }

    if step.uses_contour() {
        let c = &p.contour;
        let white = colour(CONTOUR);
        if let Some(centre) = px(c.centre) {
            for (far, label) in [(c.far_left, "far L"), (c.far_right, "far R")] {
                if let Some(f) = px(far) {
                    imgproc::line(img, centre, f, white, 1, imgproc::LINE_AA, 0)?;
                    imgproc::draw_marker(
                        img,
                        f,
                        black(),
                        imgproc::MARKER_DIAMOND,
                        14,
                        4,
                        imgproc::LINE_AA,
                    )?;
                    imgproc::draw_marker(
                        img,
                        f,
                        white,
                        imgproc::MARKER_DIAMOND,
                        14,
                        2,
                        imgproc::LINE_AA,
                    )?;
                    outlined_text(img, label, f + Point::new(9, 14), 0.4, white)?;
                }
            }
            imgproc::draw_marker(
                img,
                centre,
                black(),
                imgproc::MARKER_CROSS,
                18,
                4,
                imgproc::LINE_AA,
            )?;
            imgproc::draw_marker(
                img,
                centre,
                white,
                imgproc::MARKER_CROSS,
                18,
                2,
                imgproc::LINE_AA,
            )?;
            let mut label = "p_c".to_string();
            for (flag, text) in [
                (c.wedged_left, "wedged L"),
                (c.wedged_right, "wedged R"),
                (c.leaving_workspace, "leaving workspace"),
            ] {
                if flag {
                    label.push_str(", ");
                    label.push_str(text);
                }
            }
            // Above left of the marker: a Re-Pose grasps at p_c, and the arm's label is below
            // right.
            let w = text_width(&label, 0.4, 1)?;
            outlined_text(img, &label, centre + Point::new(-12 - w, -10), 0.4, white)?;
        }
    }

    // The arms last, on top: the command is what happened.
    for a in &step.command.arms {
        draw_arm(img, a)?;
    }
    Ok(())
}

fn draw_arm(img: &mut Mat, a: &ArmRecord) -> opencv::Result<()> {
    let Some(g) = px(a.grasp_px) else {
        return Ok(());
    };
    let right = a.side.eq_ignore_ascii_case("right");
    let c = colour(if right { ARM_RIGHT } else { ARM_LEFT });
    let aa = imgproc::LINE_AA;

    if is_holding(a) {
        imgproc::circle(img, g, 13, black(), 5, aa, 0)?;
        imgproc::circle(img, g, 13, c, 3, aa, 0)?;
    } else {
        if let Some(to) = px([a.grasp_px[0] + a.move_px[0], a.grasp_px[1] + a.move_px[1]])
            && move_len(a) > 0.5
        {
            let tip = (12.0 / f64::from(move_len(a))).min(0.4);
            imgproc::arrowed_line(img, g, to, black(), 5, aa, 0, tip)?;
            imgproc::arrowed_line(img, g, to, c, 3, aa, 0, tip)?;
        }
        if a.rotate_deg.abs() > 0.5 {
            // An arc from the jaw direction through the rotation, radius 22 px, with a head.
            let start = f64::from(a.angle_deg);
            let end = start + f64::from(a.rotate_deg);
            let axes = Size::new(22, 22);
            imgproc::ellipse(img, g, axes, 0.0, start, end, black(), 5, aa, 0)?;
            imgproc::ellipse(img, g, axes, 0.0, start, end, c, 3, aa, 0)?;
            let e = end.to_radians();
            let head = g + Point::new(
                (22.0 * e.cos()).round() as i32,
                (22.0 * e.sin()).round() as i32,
            );
            imgproc::circle(img, head, 4, c, -1, aa, 0)?;
        }
    }

    // The jaw closing direction: a bar through the grasp point.
    let th = f64::from(a.angle_deg).to_radians();
    let d = Point::new(
        (14.0 * th.cos()).round() as i32,
        (14.0 * th.sin()).round() as i32,
    );
    imgproc::line(img, g - d, g + d, black(), 6, aa, 0)?;
    imgproc::line(img, g - d, g + d, c, 3, aa, 0)?;
    imgproc::circle(img, g, 5, black(), -1, aa, 0)?;
    imgproc::circle(img, g, 4, c, -1, aa, 0)?;

    let mut label = format!("arm {}", if right { "R" } else { "L" });
    if is_holding(a) {
        label.push_str(" hold");
    }
    if a.rotate_deg.abs() > 0.5 {
        label.push_str(&format!(" rot {:+.0}deg", a.rotate_deg));
    }
    if !a.grasp {
        label.push_str(" open");
    }
    outlined_text(img, &label, g + Point::new(12, 22), 0.4, c)
}

/// Darkens `rect` of `img` to a quarter, for text over the frame.
fn darken(img: &mut Mat, rect: Rect) -> opencv::Result<()> {
    let full = Rect::new(0, 0, img.cols(), img.rows());
    let r = rect & full;
    if r.width <= 0 || r.height <= 0 {
        return Ok(());
    }
    let mut dark = Mat::default();
    Mat::roi(&*img, r)?.convert_to(&mut dark, -1, 0.25, 0.0)?;
    let mut target = Mat::roi_mut(img, r)?;
    dark.copy_to(&mut target)
}

/// Hershey fonts draw ASCII only.
fn ascii(s: &str) -> String {
    s.chars()
        .map(|ch| match ch {
            '\u{2013}' | '\u{2014}' | '\u{2212}' => '-',
            '\u{2018}' | '\u{2019}' => '\'',
            '\u{201c}' | '\u{201d}' => '"',
            c if c.is_ascii() && !c.is_ascii_control() => c,
            _ => '?',
        })
        .collect()
}

/// `text` broken at spaces into lines at most `width` px wide at `scale` (a word longer than a
/// line stands alone).
fn wrap(text: &str, width: i32, scale: f64, thickness: i32) -> opencv::Result<Vec<String>> {
    let text = ascii(text);
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        let candidate = if line.is_empty() {
            word.to_string()
        } else {
            format!("{line} {word}")
        };
        if text_width(&candidate, scale, thickness)? <= width || line.is_empty() {
            line = candidate;
        } else {
            lines.push(std::mem::replace(&mut line, word.to_string()));
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    Ok(lines)
}

fn text_width(text: &str, scale: f64, thickness: i32) -> opencv::Result<i32> {
    let mut base = 0;
    Ok(imgproc::get_text_size(
        text,
        imgproc::FONT_HERSHEY_SIMPLEX,
        scale,
        thickness,
        &mut base,
    )?
    .width)
}

/// At most `max` lines; the last one cut with "..." when there was more.
fn fit_lines(
    mut lines: Vec<String>,
    max: usize,
    width: i32,
    scale: f64,
) -> opencv::Result<Vec<String>> {
    if lines.len() <= max {
        return Ok(lines);
    }
    lines.truncate(max);
    let last = lines.last_mut().expect("max >= 1");
    loop {
        let candidate = format!("{last}...");
        if text_width(&candidate, scale, 1)? <= width || last.is_empty() {
            *last = candidate;
            break;
        }
        last.pop();
    }
    Ok(lines)
}

/// The caption strip over the top of the frame, with a bar in the outcome's colour.
fn draw_caption(img: &mut Mat, caption: &str, status: Status) -> opencv::Result<()> {
    const SCALE: f64 = 0.45;
    const LINE_H: i32 = 17;
    let width = img.cols() - 16;
    let lines = fit_lines(wrap(caption, width, SCALE, 1)?, 3, width, SCALE)?;
    let height = LINE_H * lines.len().max(1) as i32 + 9;
    darken(img, Rect::new(0, 0, img.cols(), height))?;
    imgproc::rectangle(
        img,
        Rect::new(0, height - 3, img.cols(), 3),
        status_colour(status),
        -1,
        imgproc::LINE_8,
        0,
    )?;
    for (i, line) in lines.iter().enumerate() {
        imgproc::put_text(
            img,
            line,
            Point::new(8, LINE_H * (i as i32 + 1)),
            imgproc::FONT_HERSHEY_SIMPLEX,
            SCALE,
            Scalar::all(255.0),
            1,
            imgproc::LINE_AA,
            false,
        )?;
    }
    Ok(())
}

/// What the colours mean, along the bottom of the frame.
fn draw_legend(img: &mut Mat) -> opencv::Result<()> {
    const ITEMS: [(&str, (f64, f64, f64)); 8] = [
        ("L end", LEFT_END),
        ("R end", RIGHT_END),
        ("pull", PULL),
        ("hold", HOLD),
        ("LOKI coarse->refined", LOKI),
        ("arm L", ARM_LEFT),
        ("arm R", ARM_RIGHT),
        ("p_c/far", CONTOUR),
    ];
    const SCALE: f64 = 0.35;
    let y = img.rows() - 18;
    darken(img, Rect::new(0, y, img.cols(), 18))?;
    let mut x = 8;
    for (label, c) in ITEMS {
        imgproc::circle(
            img,
            Point::new(x + 4, y + 9),
            4,
            colour(c),
            -1,
            imgproc::LINE_AA,
            0,
        )?;
        imgproc::put_text(
            img,
            label,
            Point::new(x + 12, y + 13),
            imgproc::FONT_HERSHEY_SIMPLEX,
            SCALE,
            Scalar::all(230.0),
            1,
            imgproc::LINE_AA,
            false,
        )?;
        x += 12 + text_width(label, SCALE, 1)? + 12;
    }
    Ok(())
}

fn sheet_letter(index: usize) -> String {
    let mut n = index;
    let mut s = String::new();
    loop {
        s.insert(0, char::from(b'A' + (n % 26) as u8));
        if n < 26 {
            break;
        }
        n = n / 26 - 1;
    }
    s
}

fn tile_caption(index: usize, step: &Step) -> String {
    format!(
        "{}  step {}: {} ({})",
        sheet_letter(index),
        step.step,
        step.command.primitive,
        step.outcome_text()
    )
}

/// One contact-sheet tile: the annotated frame at 320x240 with a one-line caption.
fn tile(image: &Mat, caption: &str, status: Status) -> opencv::Result<Mat> {
    const SCALE: f64 = 0.4;
    let mut t = Mat::default();
    imgproc::resize(
        image,
        &mut t,
        Size::new(TILE_W, TILE_H),
        0.0,
        0.0,
        imgproc::INTER_AREA,
    )?;
    let width = TILE_W - 10;
    let lines = fit_lines(wrap(caption, width, SCALE, 1)?, 1, width, SCALE)?;
    darken(&mut t, Rect::new(0, 0, TILE_W, 20))?;
    imgproc::rectangle(
        &mut t,
        Rect::new(0, 18, TILE_W, 2),
        status_colour(status),
        -1,
        imgproc::LINE_8,
        0,
    )?;
    if let Some(line) = lines.first() {
        imgproc::put_text(
            &mut t,
            line,
            Point::new(5, 14),
            imgproc::FONT_HERSHEY_SIMPLEX,
            SCALE,
            Scalar::all(255.0),
            1,
            imgproc::LINE_AA,
            false,
        )?;
    }
    Ok(t)
}

/// Tiles in order, `SHEET_COLS` per row (fewer columns when there are fewer tiles), separated
/// by a dark grid line.
fn contact_sheet(tiles: &[Mat]) -> opencv::Result<Mat> {
    let cols = tiles.len().clamp(1, SHEET_COLS);
    let rows = tiles.len().div_ceil(cols).max(1);
    let mut sheet = Mat::new_rows_cols_with_default(
        TILE_H * rows as i32,
        TILE_W * cols as i32,
        core::CV_8UC3,
        Scalar::all(32.0),
    )?;
    for (i, t) in tiles.iter().enumerate() {
        let r = Rect::new(
            TILE_W * (i % cols) as i32,
            TILE_H * (i / cols) as i32,
            TILE_W,
            TILE_H,
        );
        {
            let mut target = Mat::roi_mut(&mut sheet, r)?;
            t.copy_to(&mut target)?;
        }
        imgproc::rectangle(&mut sheet, r, Scalar::all(16.0), 1, imgproc::LINE_8, 0)?;
    }
    Ok(sheet)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheet_letters_and_ascii_captions() {
        assert_eq!(sheet_letter(0), "A");
        assert_eq!(sheet_letter(25), "Z");
        assert_eq!(sheet_letter(26), "AA");
        assert_eq!(ascii("a \u{2014} b \u{3c4}"), "a - b ?");
    }
}
