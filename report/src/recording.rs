//! The report of a recording (record_proc's MCAP) instead of a journal: what each channel
//! holds, the recorder's counts, the planner's decisions, and each frame perception answered
//! about drawn with the annotations recorded on it, as Foxglove's image panel shows them
//! (`figures/<stem>_NNN.png`, beside `<stem>_report.md`). A recording cut short (its recorder
//! killed) is read up to its last complete chunk, and the report says so.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use foxglove::Decode;
use foxglove::messages::{CompressedImage, ImageAnnotations, Log, points_annotation};
use mcap::read::Options;
use opencv::core::{Mat, Point, Scalar, Vector};
use opencv::{imgcodecs, imgproc};

use crate::ReportError;

/// What [`write_recording_report`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingSummary {
    pub messages: u64,
    pub figures_written: usize,
    pub report_path: PathBuf,
}

#[derive(Default)]
struct Channel {
    schema: String,
    messages: u64,
    first_ns: Option<u64>,
    last_ns: u64,
}

#[derive(Default)]
struct Recording {
    channels: BTreeMap<String, Channel>,
    /// (log time, PNG) of /camera/perceived.
    perceived: Vec<(u64, Vec<u8>)>,
    /// log time -> the annotations stamped at that frame.
    annotations: BTreeMap<u64, Vec<ImageAnnotations>>,
    decisions: Vec<(u64, String)>,
    counts: Option<String>,
    /// Why reading stopped before the file's end (a cut chunk), if it did.
    cut: Option<String>,
}

fn read(path: &Path) -> Result<Recording, ReportError> {
    let io = |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    };
    let bytes = std::fs::read(path).map_err(io)?;
    let bad = |why: String| ReportError::Recording {
        path: path.to_path_buf(),
        why,
    };
    let mut rec = Recording::default();
    // The metadata record (the recorder's counts) is outside the messages: a linear pass.
    if let Ok(records) = mcap::read::LinearReader::new(&bytes) {
        // Up to the first bad record: a reader does not get past one.
        for record in records.map_while(Result::ok) {
            if let mcap::records::Record::Metadata(m) = record
                && m.name == "record_stats"
            {
                rec.counts = m.metadata.get("counts").cloned();
            }
        }
    }
    let stream = mcap::MessageStream::new_with_options(&bytes, Options::IgnoreEndMagic.into())
        .map_err(|e| bad(e.to_string()))?;
    for message in stream {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                rec.cut = Some(e.to_string());
                break;
            }
        };
        let topic = message.channel.topic.clone();
        let t = message.log_time;
        let ch = rec.channels.entry(topic.clone()).or_default();
        ch.schema = message
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        ch.messages += 1;
        ch.first_ns.get_or_insert(t);
        ch.last_ns = t;
        match topic.as_str() {
            "/camera/perceived" => {
                if let Ok(image) = CompressedImage::decode(&message.data[..]) {
                    rec.perceived.push((t, image.data.to_vec()));
                }
            }
            "/perception/annotations" | "/planner/annotations" => {
                if let Ok(a) = ImageAnnotations::decode(&message.data[..]) {
                    rec.annotations.entry(t).or_default().push(a);
                }
            }
            "/planner/decisions" => {
                if let Ok(log) = Log::decode(&message.data[..]) {
                    rec.decisions.push((t, log.message));
                }
            }
            _ => {}
        }
    }
    if rec.channels.is_empty() {
        return Err(bad("no message could be read".to_string()));
    }
    Ok(rec)
}

fn scalar(c: Option<foxglove::messages::Color>) -> Scalar {
    let c = c.unwrap_or(foxglove::messages::Color {
        r: 1.0,
        g: 1.0,
        b: 1.0,
        a: 1.0,
    });
    Scalar::new(c.b * 255.0, c.g * 255.0, c.r * 255.0, 0.0)
}

fn pt(p: &foxglove::messages::Point2) -> Option<Point> {
    (p.x.is_finite() && p.y.is_finite() && p.x.abs() < 1e5 && p.y.abs() < 1e5)
        .then(|| Point::new(p.x.round() as i32, p.y.round() as i32))
}

/// Foxglove's ImageAnnotations drawn the way its image panel draws them: points as dots,
/// line lists as segments, strips and loops as polylines, texts at their positions.
fn draw(img: &mut Mat, annotations: &ImageAnnotations) -> opencv::Result<()> {
    for p in &annotations.points {
        let c = scalar(p.outline_color);
        let pts: Vec<Point> = p.points.iter().filter_map(pt).collect();
        let thickness = (p.thickness.round() as i32).clamp(1, 8);
        let kind = points_annotation::Type::try_from(p.r#type).unwrap_or_default();
        match kind {
            points_annotation::Type::LineList => {
                for pair in pts.chunks_exact(2) {
                    imgproc::line(img, pair[0], pair[1], c, thickness, imgproc::LINE_AA, 0)?;
                }
            }
            points_annotation::Type::LineStrip | points_annotation::Type::LineLoop => {
                for pair in pts.windows(2) {
                    imgproc::line(img, pair[0], pair[1], c, thickness, imgproc::LINE_AA, 0)?;
                }
                if kind == points_annotation::Type::LineLoop && pts.len() > 2 {
                    let (a, b) = (pts[pts.len() - 1], pts[0]);
                    imgproc::line(img, a, b, c, thickness, imgproc::LINE_AA, 0)?;
                }
            }
            _ => {
                for q in pts {
                    imgproc::circle(img, q, 5, c, -1, imgproc::LINE_AA, 0)?;
                }
            }
        }
    }
    for t in &annotations.texts {
        let Some(at) = t.position.as_ref().and_then(pt) else {
            continue;
        };
        let words: String = t
            .text
            .chars()
            .map(|ch| if ch.is_ascii() { ch } else { '?' })
            .collect();
        // A dark outline under the text keeps it legible on any part of the frame.
        for (colour, thickness) in [(Scalar::all(0.0), 3), (scalar(t.text_color), 1)] {
            imgproc::put_text(
                img,
                &words,
                at,
                imgproc::FONT_HERSHEY_SIMPLEX,
                0.4,
                colour,
                thickness,
                imgproc::LINE_AA,
                false,
            )?;
        }
    }
    Ok(())
}

fn render(png: &[u8], annotations: &[ImageAnnotations]) -> opencv::Result<Mat> {
    let mut img = imgcodecs::imdecode(&Vector::<u8>::from_slice(png), imgcodecs::IMREAD_COLOR)?;
    for a in annotations {
        draw(&mut img, a)?;
    }
    Ok(img)
}

fn seconds(ns: u64, from: u64) -> f64 {
    ns.saturating_sub(from) as f64 / 1e9
}

/// Reads the recording `path` and writes, beside it, `<stem>_report.md` and
/// `figures/<stem>_NNN.png` (one per frame perception answered about, annotated).
pub fn write_recording_report(path: &Path) -> Result<RecordingSummary, ReportError> {
    let rec = read(path)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording".to_string());
    let figures = dir.join("figures");
    std::fs::create_dir_all(&figures).map_err(|source| ReportError::Io {
        path: figures.clone(),
        source,
    })?;
    let start = rec
        .channels
        .values()
        .filter_map(|c| c.first_ns)
        .min()
        .unwrap_or(0);
    let mut written = vec![];
    for (i, (t, png)) in rec.perceived.iter().enumerate() {
        let annotations = rec.annotations.get(t).map(Vec::as_slice).unwrap_or(&[]);
        let name = format!("{stem}_{:03}.png", i + 1);
        let image = render(png, annotations).map_err(|source| ReportError::OpenCv {
            what: name.clone(),
            source,
        })?;
        let out = figures.join(&name);
        let ok = imgcodecs::imwrite(&out, &image, &Vector::new()).map_err(|source| {
            ReportError::OpenCv {
                what: name.clone(),
                source,
            }
        })?;
        if !ok {
            return Err(ReportError::ImageWrite(out));
        }
        written.push((seconds(*t, start), name, annotations.len()));
    }

    let file = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut md = String::new();
    let messages: u64 = rec.channels.values().map(|c| c.messages).sum();
    let _ = writeln!(md, "# Recording {file}\n");
    match &rec.cut {
        Some(why) => {
            let _ = writeln!(
                md,
                "Cut short (its recorder did not close it): read up to its last complete \
                 chunk ({why}).\n"
            );
        }
        None => {
            let _ = writeln!(md, "Closed cleanly.\n");
        }
    }
    let _ = writeln!(md, "| channel | schema | messages | from s | to s |");
    let _ = writeln!(md, "|---|---|---|---|---|");
    for (topic, c) in &rec.channels {
        let _ = writeln!(
            md,
            "| `{topic}` | {} | {} | {:.2} | {:.2} |",
            c.schema,
            c.messages,
            seconds(c.first_ns.unwrap_or(start), start),
            seconds(c.last_ns, start)
        );
    }
    let _ = writeln!(md, "\n{messages} messages in all.\n");
    if let Some(counts) = &rec.counts {
        let _ = writeln!(
            md,
            "The recorder's counts (received, dropped by the bus before it read them, \
             thinned by rate, written):\n\n```json\n{counts}\n```\n"
        );
    }
    let _ = writeln!(md, "## The planner's decisions\n");
    if rec.decisions.is_empty() {
        let _ = writeln!(md, "None recorded.");
    }
    for (t, words) in &rec.decisions {
        let _ = writeln!(md, "- {:.2} s: {words}", seconds(*t, start));
    }
    let _ = writeln!(
        md,
        "\n## The frames perception answered about\n\nEach drawn with the annotations \
         recorded on it (HULK's keypoints, LOKI's grasps, the contour's points, the \
         planner's grasps and moves), as Foxglove's image panel shows them.\n"
    );
    for (s, name, n) in &written {
        let _ = writeln!(
            md,
            "- {s:.2} s, {n} annotation messages: ![{name}](figures/{name})"
        );
    }
    let report_path = dir.join(format!("{stem}_report.md"));
    std::fs::write(&report_path, md).map_err(|source| ReportError::Io {
        path: report_path.clone(),
        source,
    })?;
    Ok(RecordingSummary {
        messages,
        figures_written: written.len(),
        report_path,
    })
}
