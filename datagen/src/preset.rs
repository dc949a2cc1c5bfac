//! How much data each preset makes. `full` is what the shipped models were trained on; `smoke`
//! is a few of everything, for the test suite's end-to-end run of the training pipeline.

/// What one split (train, val or select) is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitPlan {
    pub name: &'static str,
    /// Knot seeds, each used for every tier. Train, val and select seeds are disjoint.
    pub seeds: std::ops::RangeInclusive<u64>,
    /// Oracle Node Deletions executed per episode after the generated knot.
    pub moves: u32,
    /// Frames of each primitive's approach, the tools in view (see `episodes`).
    pub approach_frames: bool,
    /// HULK frames rendered per cable state, each with its own placement and appearance.
    pub hulk_views: usize,
    /// LOKI crops of Fig. 3's overlapping cylinders.
    pub cylinder_crops: usize,
    /// SPiDERMan frames per cable state.
    pub density_views: usize,
    /// SPiDERMan frames of knot-free looped cables (0 to 3 crossings).
    pub looped_cables: usize,
    /// Of each state's HULK and SPiDERMan views (and of the looped cables, counted by the
    /// same number of views), the last `varied_views` are varied (`views::Variation`): a
    /// real camera will differ from the renderer. The others are the renderer's own look.
    pub varied_views: usize,
}

impl SplitPlan {
    /// The held-out split's plan on the selection seeds: `select`, frames like val's, on which
    /// the trainers choose their epoch.
    pub fn selection_twin(&self, seeds: std::ops::RangeInclusive<u64>) -> SplitPlan {
        SplitPlan {
            name: "select",
            seeds,
            ..self.clone()
        }
    }

    /// Whether view `view` of `views` is varied.
    pub fn is_varied(&self, view: usize, views: usize) -> bool {
        view + self.varied_views >= views.max(1)
    }

    /// The held-out split again in the varied look, every view: `val_varied`, reported beside
    /// the default look. Its LOKI crops are those of its frames (no synthetic cylinders), and
    /// it has no looped cables.
    pub fn varied_twin(&self) -> SplitPlan {
        SplitPlan {
            name: "val_varied",
            varied_views: self.hulk_views.max(self.density_views),
            cylinder_crops: 0,
            looped_cables: 0,
            ..self.clone()
        }
    }
}

/// A dataset's splits: `train`, `val` (held-out seeds: the model cards' figures) and `select`
/// (the seeds the trainers choose their epoch on).
#[derive(Debug, Clone, PartialEq)]
pub struct Preset {
    pub name: &'static str,
    pub splits: [SplitPlan; 3],
}

/// Largest offset, pixels, between a LOKI crop's centre and its true grasp point: the error of
/// HULK's keypoints that LOKI has to correct.
pub const CROP_JITTER_PX: f64 = 12.0;

/// The seeds that never train: the model cards' held-out knots (1001-1006) and the table's
/// (2001-2012).
pub const HELD_OUT_SEEDS: std::ops::RangeInclusive<u64> = 1001..=2012;

/// Whether `seed` is held out: evaluated on, never trained on.
pub fn is_held_out(seed: u64) -> bool {
    HELD_OUT_SEEDS.contains(&seed)
}

/// The seeds the trainers select their epoch on (the `select` split): kept apart from the
/// training split, and not the held-out seeds, so that the held-out figures judge a model
/// without having chosen it.
pub const SELECTION_SEEDS: std::ops::RangeInclusive<u64> = 901..=906;

/// Whether `seed` is one the trainers select on: never trained on, never a held-out figure.
pub fn is_selection(seed: u64) -> bool {
    SELECTION_SEEDS.contains(&seed)
}

/// Why a range of training seeds was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SeedsError {
    /// Not `first-last` with two unsigned integers.
    Malformed(String),
    /// The first seed is after the last.
    Reversed(String),
    /// The range overlaps the held-out seeds of the model cards (1001-1006) or of the table
    /// (2001-2012), which never train.
    HeldOut(String),
    /// The range overlaps the selection seeds (901-906), which never train either.
    Selection(String),
}

impl std::fmt::Display for SeedsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SeedsError::Malformed(s) => write!(f, "seeds {s}: expected first-last, e.g. 1-30"),
            SeedsError::Reversed(s) => write!(f, "seeds {s}: the first is after the last"),
            SeedsError::HeldOut(s) => write!(
                f,
                "seeds {s} overlap the held-out seeds (1001-1006, 2001-2012)"
            ),
            SeedsError::Selection(s) => write!(
                f,
                "seeds {s} overlap the selection seeds (901-906), which the trainers choose their epoch on"
            ),
        }
    }
}

impl std::error::Error for SeedsError {}

/// Parses a range of training seeds, `first-last`, refusing any held-out or selection seed.
pub fn parse_train_seeds(s: &str) -> Result<std::ops::RangeInclusive<u64>, SeedsError> {
    let malformed = || SeedsError::Malformed(s.to_string());
    let (a, b) = s.split_once('-').ok_or_else(malformed)?;
    let a = a.trim().parse::<u64>().map_err(|_| malformed())?;
    let b = b.trim().parse::<u64>().map_err(|_| malformed())?;
    if a > b {
        return Err(SeedsError::Reversed(s.to_string()));
    }
    if a <= *HELD_OUT_SEEDS.end() && b >= *HELD_OUT_SEEDS.start() {
        return Err(SeedsError::HeldOut(s.to_string()));
    }
    if a <= *SELECTION_SEEDS.end() && b >= *SELECTION_SEEDS.start() {
        return Err(SeedsError::Selection(s.to_string()));
    }
    Ok(a..=b)
}

/// The full preset's held-out split.
const FULL_VAL: SplitPlan = SplitPlan {
    name: "val",
    seeds: 1001..=1006,
    moves: 8,
    approach_frames: true,
    hulk_views: 2,
    cylinder_crops: 600,
    density_views: 4,
    looped_cables: 60,
    varied_views: 0,
};

/// The smoke preset's held-out split: one seed, its knots as generated.
const SMOKE_VAL: SplitPlan = SplitPlan {
    name: "val",
    seeds: 1001..=1001,
    moves: 0,
    approach_frames: false,
    hulk_views: 1,
    cylinder_crops: 10,
    density_views: 1,
    looped_cables: 4,
    varied_views: 0,
};

impl Preset {
    /// The same preset on other training seeds: a smaller (or larger) retrain, recorded in the
    /// manifest. The validation and selection splits keep their seeds.
    pub fn with_train_seeds(mut self, seeds: std::ops::RangeInclusive<u64>) -> Preset {
        self.splits[0].seeds = seeds;
        self
    }

    pub fn named(name: &str) -> Option<Preset> {
        match name {
            "full" => Some(Preset {
                name: "full",
                splits: [
                    SplitPlan {
                        name: "train",
                        // With the DAgger round and the training, a retrain in 2 hours on 2 cores.
                        seeds: 1..=18,
                        // Step 2's knots take 3-7 Node Deletions (O's medians on the held-out
                        // table): eight moves reach the late, loose states as well.
                        moves: 8,
                        approach_frames: true,
                        hulk_views: 4,
                        cylinder_crops: 8000,
                        density_views: 6,
                        looped_cables: 600,
                        // Half the HULK frames, a third of SPiDERMan's.
                        varied_views: 2,
                    },
                    FULL_VAL.clone(),
                    // As many states as val, of the seeds kept apart for the choice of epoch.
                    FULL_VAL.selection_twin(SELECTION_SEEDS),
                ],
            }),
            "smoke" => Some(Preset {
                name: "smoke",
                splits: [
                    SplitPlan {
                        name: "train",
                        seeds: 1..=1,
                        moves: 1,
                        approach_frames: true,
                        hulk_views: 2,
                        cylinder_crops: 40,
                        density_views: 2,
                        looped_cables: 8,
                        varied_views: 1,
                    },
                    SMOKE_VAL.clone(),
                    SMOKE_VAL.selection_twin(901..=901),
                ],
            }),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn train_seeds_parse_and_refuse_held_out_ones() {
        assert_eq!(parse_train_seeds("1-12"), Ok(1..=12));
        assert_eq!(parse_train_seeds(" 3 - 3"), Ok(3..=3));
        assert!(matches!(
            parse_train_seeds("12"),
            Err(SeedsError::Malformed(_))
        ));
        assert!(matches!(
            parse_train_seeds("a-3"),
            Err(SeedsError::Malformed(_))
        ));
        assert!(matches!(
            parse_train_seeds("5-2"),
            Err(SeedsError::Reversed(_))
        ));
        assert!(matches!(
            parse_train_seeds("950-1001"),
            Err(SeedsError::HeldOut(_))
        ));
        assert!(matches!(
            parse_train_seeds("2012-2013"),
            Err(SeedsError::HeldOut(_))
        ));
        assert_eq!(parse_train_seeds("2013-2020"), Ok(2013..=2020));
        assert!(matches!(
            parse_train_seeds("880-901"),
            Err(SeedsError::Selection(_))
        ));
        assert!(matches!(
            parse_train_seeds("906-906"),
            Err(SeedsError::Selection(_))
        ));
        assert_eq!(parse_train_seeds("907-1000"), Ok(907..=1000));
    }

    #[test]
    fn other_train_seeds_leave_the_validation_split_alone() {
        let full = Preset::named("full").unwrap();
        let small = full.clone().with_train_seeds(1..=12);
        assert_eq!(small.splits[0].seeds, 1..=12);
        assert_eq!(small.splits[1], full.splits[1]);
        assert_eq!(small.splits[2], full.splits[2]);
    }

    #[test]
    fn the_three_splits_draw_on_disjoint_seeds() {
        for name in ["full", "smoke"] {
            let [train, val, select] = Preset::named(name).unwrap().splits;
            assert_eq!(
                (train.name, val.name, select.name),
                ("train", "val", "select")
            );
            assert!(
                train
                    .seeds
                    .clone()
                    .all(|s| !is_held_out(s) && !is_selection(s))
            );
            assert!(val.seeds.clone().all(is_held_out));
            assert!(select.seeds.clone().all(is_selection));
            // The epoch is chosen on frames like the held-out ones.
            assert_eq!(select.moves, val.moves);
            assert_eq!(select.hulk_views, val.hulk_views);
            assert_eq!(select.varied_views, 0);
        }
    }
}
