//! # spinetwin-core
//!
//! The control core of spinetwin, shared by every backend (simulation, hardware, replay).
//! It owns the small device traits ([`hal`]), the perception interface ([`localizer`]),
//! tracking ([`tracking`]), the control laws ([`control`]), the scan procedure
//! ([`procedure`]), the per-cycle controller ([`controller`]), the one control loop
//! ([`scan_loop`]), metrics ([`metrics`]) and the typed scenario configuration ([`config`]).
//!
//! Nothing here talks to a device or reads the wall clock: time comes from an injected
//! [`hal::Clock`], so the same loop runs deterministically in simulation and on the robot.
//!
//! ## Frames and sign conventions
//! * `base`: the robot base. `tcp`: the probe face centre; +z along the probe axis into
//!   the patient, +y along the spine toward the head (the climb direction), +x lateral.
//! * `init`: the TCP pose when the scan starts (the paper's Init frame); the workspace box
//!   is expressed in it.
//! * Wrenches are the load the tool applies to the patient, at the TCP, in the TCP frame,
//!   so pressing gives a positive `f_z` (the paper's `F_curr = f_z`).
//! * Image: column `u` (0..640) and row `v` (0..480, depth). The default probe calibration
//!   maps image +u to TCP -x, as in the published rig, so the paper's law `v_x = -K dx`
//!   moves the probe toward the spinous process.

pub mod anatomy;
pub mod config;
pub mod control;
pub mod controller;
pub mod curvature;
pub mod gravity;
pub mod hal;
pub mod localizer;
pub mod metrics;
pub mod pilot;
pub mod probe;
pub mod procedure;
pub mod reconstruction;
pub mod report;
pub mod scan_loop;
pub mod session;
pub mod tracking;
pub mod truth;
pub mod zeroing;
