//! Kept cable states are the training data: a state read back from the store renders to the
//! very frame the generator wrote for it, pixel for pixel, and a rendered dataset takes every
//! kept training episode, not only its preset's seeds.

use datagen::episodes::{CableSample, Phase, Source, ToolView};
use datagen::preset::{Preset, SplitPlan};
use datagen::store::{EpisodeKey, StateStore, stamp};
use datagen::{Generator, episodes::knot_world};
use sim::knots::Tier;
use stack_config::StackConfig;

/// A preset that simulates nothing: the knots as generated (read from the suite's kept knots),
/// no Node Deletion after them.
fn knots_only() -> Preset {
    let plan = |name, seeds| SplitPlan {
        name,
        seeds,
        moves: 0,
        approach_frames: false,
        hulk_views: 2,
        cylinder_crops: 1,
        density_views: 1,
        looped_cables: 1,
        // One view of each state in the varied look: it re-renders exactly too.
        varied_views: 1,
    };
    Preset {
        name: "test",
        splits: [
            plan("train", 1..=1),
            plan("val", 1001..=1001),
            plan("select", 901..=901),
        ],
    }
}

fn read_png(path: &std::path::Path) -> Vec<u8> {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    buf
}

#[test]
fn a_kept_state_renders_to_the_frame_the_generator_wrote_and_kept_seeds_are_rendered() {
    let guard = test_support::temp_dir("datagen_kept_states");
    let states_dir = guard.path().join("states");
    let out = guard.path().join("data");
    let config = StackConfig::defaults().unwrap();
    let kept_knots = test_support::knots::dir();

    // An episode kept by an earlier run, of a seed the preset does not name: the tier 1 seed 2
    // knot with a tool in view, as a primitive's approach sees it.
    let knot = knot_world(Tier::T1, 2, Some(&kept_knots)).unwrap();
    let mut approach = CableSample::at_rest(1, 2, 0, Source::Oracle, knot.positions().to_vec());
    approach.phase = Phase::Approach;
    approach.tools[0] = Some(ToolView {
        tip: [-0.02, 0.01, 0.012],
        approach: [0.0, 0.0, -1.0],
        closing: [0.0, 1.0, 0.0],
        jaw_angle_rad: 0.8,
    });
    let earlier = EpisodeKey {
        tier: 1,
        seed: 2,
        moves: 0,
        approach_frames: false,
        policy: None,
    };
    let store = StateStore::open(&states_dir, &stamp(&config)).unwrap();
    store
        .write(&earlier, std::slice::from_ref(&approach))
        .unwrap();
    // A selection seed's episode kept before the run: it renders into select/, never train/.
    let selection = EpisodeKey {
        seed: 901,
        ..earlier
    };
    let knot = knot_world(Tier::T1, 901, Some(&kept_knots)).unwrap();
    let rest = CableSample::at_rest(1, 901, 0, Source::Oracle, knot.positions().to_vec());
    store.write(&selection, &[rest]).unwrap();

    let mut generator = Generator::new(config.clone(), 2)
        .unwrap()
        .with_store(&states_dir)
        .unwrap();
    generator.kept_knots = Some(kept_knots);
    generator.run(&knots_only(), &out).unwrap();

    // The preset's seeds were kept (5 tiers, train, val and select), beside the earlier episode.
    let store = generator.store.as_ref().unwrap();
    assert_eq!(store.episodes().unwrap().len(), 16);
    let manifest = store.manifest().unwrap().unwrap();
    assert_eq!(
        manifest.train_states, 6,
        "5 knots of seed 1 and the kept one"
    );
    assert_eq!(manifest.heldout_states, 5);
    // The selection seed's states are counted apart and render into select/, never train/.
    assert_eq!(manifest.select_states, 5);
    let select_meta = std::fs::read_to_string(out.join("hulk/select/meta.csv")).unwrap();
    assert_eq!(
        select_meta.lines().skip(1).count(),
        10,
        "5 states x 2 views"
    );
    assert!(
        select_meta
            .lines()
            .skip(1)
            .all(|l| l.split(',').nth(2) == Some("901"))
    );
    assert_eq!(manifest.approach_states, 1);

    // Every train frame, re-rendered from the state read back from the store, is the PNG the
    // generator wrote; the kept seed is among them.
    let meta = std::fs::read_to_string(out.join("hulk/train/meta.csv")).unwrap();
    let rows: Vec<Vec<String>> = meta
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 12, "6 states x 2 views");
    let mut seen_kept = 0;
    for row in &rows {
        let (j, tier, seed): (usize, u32, u64) = (
            row[0].parse().unwrap(),
            row[1].parse().unwrap(),
            row[2].parse().unwrap(),
        );
        let key = EpisodeKey {
            tier,
            seed,
            moves: 0,
            approach_frames: false,
            policy: None,
        };
        let states = store
            .read(&key)
            .unwrap()
            .expect("every rendered episode is kept");
        let state = &states[0];
        let (rgb, _) = generator
            .render_hulk_frame(state, &knots_only().splits[0], 1, j)
            .unwrap();
        let written = read_png(&out.join(format!("hulk/train/images/{j:05}.png")));
        assert!(
            rgb == written,
            "frame {j} (tier {tier} seed {seed}) re-rendered differs in {} bytes",
            rgb.iter().zip(&written).filter(|(a, b)| a != b).count()
        );
        if seed == 2 {
            seen_kept += 1;
            assert_eq!(row[7], "approach");
        }
    }
    assert_eq!(
        seen_kept, 2,
        "the kept episode's state rendered in both views"
    );
}
