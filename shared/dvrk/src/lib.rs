//! The da Vinci Research Kit's patient side manipulator, as both the arm controller and the
//! simulated robot need it: kinematics and the bilateral workcell, the sawSocketStreamer
//! protocol and who may speak on its link, and the joint model of the simulated PSM.

// Joint loops index several parallel per-joint tables (limits, tolerances, both arms): the
// joint number reads clearer than a zip of iterators.
#![allow(clippy::needless_range_loop)]

pub mod kinematics;
pub mod link;
pub mod protocol;
pub mod psm_model;
