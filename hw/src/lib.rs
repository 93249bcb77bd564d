//! spinetwin-hw
