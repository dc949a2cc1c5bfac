//! How much data each preset makes. `full` is what the shipped models were trained on; `smoke`
//! is a few of everything, for the test suite's end-to-end run of the training pipeline.

/// What one split (train or val) is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitPlan {
    pub name: &'static str,
    /// Knot seeds, each used for every tier. Train and val seeds are disjoint.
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
}

#[derive(Debug, Clone, PartialEq)]
pub struct Preset {
    pub name: &'static str,
    pub splits: [SplitPlan; 2],
}

/// Largest offset, pixels, between a LOKI crop's centre and its true grasp point: the error of
/// HULK's keypoints that LOKI has to correct.
pub const CROP_JITTER_PX: f64 = 12.0;

impl Preset {
    pub fn named(name: &str) -> Option<Preset> {
        match name {
            "full" => Some(Preset {
                name: "full",
                splits: [
                    SplitPlan {
                        name: "train",
                        seeds: 1..=30,
                        moves: 4,
                        approach_frames: true,
                        hulk_views: 4,
                        cylinder_crops: 8000,
                        density_views: 6,
                        looped_cables: 600,
                    },
                    SplitPlan {
                        name: "val",
                        seeds: 1001..=1006,
                        moves: 4,
                        approach_frames: true,
                        hulk_views: 2,
                        cylinder_crops: 600,
                        density_views: 4,
                        looped_cables: 60,
                    },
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
                    },
                    SplitPlan {
                        name: "val",
                        seeds: 1001..=1001,
                        moves: 0,
                        approach_frames: false,
                        hulk_views: 1,
                        cylinder_crops: 10,
                        density_views: 1,
                        looped_cables: 4,
                    },
                ],
            }),
            _ => None,
        }
    }
}
