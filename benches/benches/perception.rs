//! perception_proc's stages on a simulated knot frame, with 2 ONNX Runtime threads, and the
//! same stages with the authors' architectures (random weights) through the same runtime:
//! - hulk: normalise the frame, run HULK, decode the four heatmaps;
//! - loki_4_crops: cut and normalise four 60 x 60 crops, run LOKI once on the batch, decode;
//! - density_stage: SPiDERMan on the new frame plus four comparisons against cached scores;
//! - contour: the OpenCV contour analysis of Sec. V-B;
//! - full_query: one step of Algorithm 1 through `Perception::answer` (HULK, contour, LOKI on
//!   four keypoints, density with four comparisons, store the keyframe).
//!
//! Baselines (files from `python -m untangle_train.baseline --out runs/baseline_models`):
//! dilated ResNet-34 stride 8 HULK on the frame and LOKI on four 200 x 200 crops, ResNet-34
//! SPiDERMan on a 6-channel pair (one pair, and the four pairs of a query as one batch).
//!
//! Run: `bash scripts/bench_perception.sh` (makes the baseline files, runs this, prints the table).

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::TensorRef;

use bus::fixed::FixedVec;
use bus::messages::{
    DensityComparison, FRAME_BYTES, ImageRef, PerceptionRequest, PerceptionResponse, PixelPoint,
};
use perception_proc::Perception;
use perception_proc::contour::{ContourAnalyzer, ContourParams};
use perception_proc::decode::{
    HULK_DECODE_STEP, LOKI_DECODE_STEP, decode_angle, decode_heatmap, density_probability,
};
use perception_proc::models::{CROP_PX, Models, runtime};
use perception_proc::preprocess::{Normaliser, crop_origin};
use sim::knots::Tier;
use stack_config::StackConfig;

const W: usize = 640;
const H: usize = 480;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn baseline_session(file: &str) -> Option<Session> {
    let path = root().join("runs/baseline_models").join(file);
    if !path.is_file() {
        eprintln!(
            "baseline {} missing: run scripts/bench_perception.sh",
            path.display()
        );
        return None;
    }
    let env = runtime(2).unwrap();
    Some(
        Session::builder(env)
            .unwrap()
            .with_optimization_level(GraphOptimizationLevel::All)
            .unwrap()
            .with_intra_threads(2)
            .unwrap()
            .with_inter_threads(1)
            .unwrap()
            .commit_from_file(&path)
            .unwrap(),
    )
}

fn comparison(first: ImageRef, second: ImageRef) -> DensityComparison {
    DensityComparison { first, second }
}

fn bench(c: &mut Criterion) {
    let mut config = StackConfig::defaults().unwrap();
    config.perception.models_dir = root().join("models").to_string_lossy().into_owned();
    config.perception.threads = 2;
    config.ipc.max_frame_age_ms = 1e9;
    let frame = test_support::frames::knot_frame(Tier::T3, 1001, &config);
    let pixels = &frame.pixels[..FRAME_BYTES];
    let mut models = Models::load(Path::new(&config.perception.models_dir), 2).unwrap();
    let norm = Normaliser::new();
    let mut input = vec![0.0f32; 3 * W * H];
    let mut crops = vec![0.0f32; 4 * 3 * CROP_PX * CROP_PX];
    norm.frame(pixels, W, H, &mut input);
    let points: Vec<PixelPoint> = models
        .hulk(&input, |m| {
            (0..4)
                .map(|k| {
                    let p = decode_heatmap(&m[k * W * H..(k + 1) * W * H], H, W, HULK_DECODE_STEP)
                        .unwrap();
                    PixelPoint::new(p.x as f32, p.y as f32)
                })
                .collect()
        })
        .unwrap();

    let mut g = c.benchmark_group("perception_2_threads");
    g.sample_size(30)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1));
    g.bench_function("hulk", |b| {
        b.iter(|| {
            norm.frame(black_box(pixels), W, H, &mut input);
            models
                .hulk(&input, |m| {
                    (0..4)
                        .map(|k| {
                            decode_heatmap(&m[k * W * H..(k + 1) * W * H], H, W, HULK_DECODE_STEP)
                                .unwrap()
                                .x
                        })
                        .sum::<f64>()
                })
                .unwrap()
        })
    });
    g.bench_function("loki_4_crops", |b| {
        b.iter(|| {
            let plane = 3 * CROP_PX * CROP_PX;
            for (i, p) in points.iter().enumerate() {
                norm.crop(
                    pixels,
                    W,
                    crop_origin(*p, W, H),
                    &mut crops[i * plane..(i + 1) * plane],
                );
            }
            models
                .loki(&crops, 4, |angles, heat| {
                    (0..4)
                        .map(|i| {
                            let hp = CROP_PX * CROP_PX;
                            decode_angle(angles[2 * i], angles[2 * i + 1]).unwrap()
                                + decode_heatmap(
                                    &heat[i * hp..(i + 1) * hp],
                                    CROP_PX,
                                    CROP_PX,
                                    LOKI_DECODE_STEP,
                                )
                                .unwrap()
                                .x
                        })
                        .sum::<f64>()
                })
                .unwrap()
        })
    });
    let cached = [0.3f32, 0.8, 1.1, 0.5];
    g.bench_function("density_stage", |b| {
        b.iter(|| {
            let s = models.spiderman(black_box(&input), 1, |s| s[0]).unwrap();
            cached
                .iter()
                .map(|&k| density_probability(s, k))
                .sum::<f64>()
        })
    });
    let mut contour = ContourAnalyzer::new(ContourParams::from_config(&config));
    g.bench_function("contour", |b| {
        b.iter(|| {
            contour
                .analyse(
                    black_box(pixels),
                    640,
                    480,
                    PixelPoint::new(20.0, 460.0),
                    PixelPoint::new(620.0, 460.0),
                )
                .unwrap()
        })
    });
    drop(models);
    let mut perception = Perception::start(&config).unwrap();
    let keyframe = |t: u32| ImageRef::keyframe(t);
    let current = ImageRef::current();
    let reference = ImageRef::reference();
    let mut response = PerceptionResponse::default();
    for t in 0..3 {
        let store = PerceptionRequest {
            store_keyframe: 1,
            store_as_keyframe: t,
            ..Default::default()
        };
        perception.answer(&store, &frame, &mut response);
    }
    // Algorithm 1's busiest step: Eq. 3 (against I_t'-1, I_t'-2) and Eq. 4 (I_t'-5 is not
    // stored this early, so I_t' and I_ref), four keypoints refined, the frame stored.
    let request = PerceptionRequest {
        refine_mask: 0b1111,
        comparisons: FixedVec::from_slice(&[
            comparison(current, keyframe(2)),
            comparison(current, keyframe(1)),
            comparison(current, keyframe(0)),
            comparison(current, reference),
        ])
        .unwrap(),
        store_keyframe: 1,
        store_as_keyframe: 3,
        ..Default::default()
    };
    g.bench_function("full_query", |b| {
        b.iter(|| {
            perception.answer(black_box(&request), &frame, &mut response);
            assert_eq!(response.status, 0, "{}", response.error.as_str());
        })
    });
    g.finish();
    let t = response.timings;
    eprintln!(
        "full_query, last run: hulk {:.2} ms, contour {:.2} ms, loki {:.2} ms, density {:.2} ms, capture to answer {:.2} ms",
        t.stage_ns[0] as f64 / 1e6,
        t.stage_ns[3] as f64 / 1e6,
        t.stage_ns[1] as f64 / 1e6,
        t.stage_ns[2] as f64 / 1e6,
        t.total_ns as f64 / 1e6
    );
    drop(perception);

    let mut g = c.benchmark_group("baseline_authors_2_threads");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(8))
        .warm_up_time(Duration::from_secs(1));
    if let Some(mut s) = baseline_session("hulk_resnet34.onnx") {
        g.bench_function("hulk_resnet34", |b| {
            b.iter(|| {
                norm.frame(black_box(pixels), W, H, &mut input);
                let t = TensorRef::from_array_view(([1usize, 3, H, W], &input[..])).unwrap();
                let out = s.run(ort::inputs!["image" => t]).unwrap();
                let (_, m) = out["heatmaps"].try_extract_tensor::<f32>().unwrap();
                (0..4)
                    .map(|k| {
                        decode_heatmap(&m[k * W * H..(k + 1) * W * H], H, W, 1)
                            .unwrap()
                            .x
                    })
                    .sum::<f64>()
            })
        });
    }
    if let Some(mut s) = baseline_session("loki_resnet34.onnx") {
        let crops200 = vec![0.1f32; 4 * 3 * 200 * 200];
        g.bench_function("loki_resnet34_4_crops", |b| {
            b.iter(|| {
                let t = TensorRef::from_array_view(([4usize, 3, 200, 200], &crops200[..])).unwrap();
                let out = s.run(ort::inputs!["crop" => t]).unwrap();
                let (_, m) = out["offset_heatmap"].try_extract_tensor::<f32>().unwrap();
                (0..4)
                    .map(|i| {
                        decode_heatmap(&m[i * 40_000..(i + 1) * 40_000], 200, 200, 1)
                            .unwrap()
                            .x
                    })
                    .sum::<f64>()
            })
        });
    }
    if let Some(mut s) = baseline_session("spiderman_resnet34.onnx") {
        let pairs = vec![0.1f32; 4 * 6 * W * H];
        for n in [1usize, 4] {
            g.bench_function(format!("spiderman_resnet34_{n}_pairs"), |b| {
                b.iter(|| {
                    let t = TensorRef::from_array_view(([n, 6, H, W], &pairs[..n * 6 * W * H]))
                        .unwrap();
                    let out = s.run(ort::inputs!["pair" => t]).unwrap();
                    let (_, v) = out["logit"].try_extract_tensor::<f32>().unwrap();
                    v[0]
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
