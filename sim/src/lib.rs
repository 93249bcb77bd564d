//! spinetwin-sim
