//! Training data from the simulator, in the on-disk format of `training/DATASETS.md`: HULK
//! frames of knots along the BRUCE oracle's untangling sequences with their four keypoints,
//! LOKI crops (Fig. 3's overlapping cylinders and crops of those frames around jittered
//! keypoints) with grasp angles and offsets, and SPiDERMan frames with their crossing counts.

pub mod cylinders;
pub mod episodes;
pub mod generate;
pub mod loops;
pub mod preset;
pub mod states;
pub mod store;
pub mod views;
pub mod write;

pub use generate::{Counts, Generator};
pub use preset::Preset;
