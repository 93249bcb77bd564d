//! Hardware-in-the-loop, device by device: each hardware driver against the twin's
//! protocol emulator on loopback, in real time.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::Vector3;
use spinetwin_core::hal::{
    Arm, DeviceError, ForceTorqueSensor, FrameSource, SpeedCommand, Twist, error_chain,
};
use spinetwin_emulate::{Emulator, EmulatorConfig, Fault};
use spinetwin_hw::clock::WallClock;
use spinetwin_hw::ft300::{Ft300, FtLink};
use spinetwin_hw::ur::UrArm;
use spinetwin_protocols::ur::Generation;
use std::time::{Duration, Instant};

mod common;
use common::{mild_off_skin as scenario, mounting, serial, ur_config};

fn quiet() -> EmulatorConfig {
    EmulatorConfig {
        ft_serial: false,
        render: false,
        ..EmulatorConfig::default()
    }
}

/// Keep commanding `v` (TCP frame) for `secs`, returning the last state.
fn drive(
    arm: &mut UrArm,
    v: Vector3<f64>,
    secs: f64,
) -> Result<spinetwin_core::hal::ArmState, DeviceError> {
    let t0 = Instant::now();
    let cmd = SpeedCommand {
        twist_tcp: Twist {
            linear: v,
            angular: Vector3::zeros(),
        },
        linear_accel: 0.5,
        angular_accel: 1.0,
        hold: 0.1,
    };
    loop {
        let s = arm.state()?;
        arm.speed_tcp(&cmd)?;
        if t0.elapsed().as_secs_f64() > secs {
            return Ok(s);
        }
        std::thread::sleep(Duration::from_millis(33));
    }
}

#[test]
fn the_ur_driver_negotiates_moves_the_twin_and_stops_with_the_watchdog() {
    let _one = serial();
    for generation in [Generation::Cb3, Generation::ESeries] {
        let emu = Emulator::start(
            &scenario(),
            &EmulatorConfig {
                generation,
                ..quiet()
            },
        )
        .unwrap();
        let mut arm = UrArm::connect(&ur_config(&emu), WallClock::new()).unwrap();
        assert_eq!(
            arm.info.generation, generation,
            "taken from the controller version"
        );
        // Sustained rate: packages over one second (commanding rest meanwhile, or the
        // watchdog would stop the program).
        let p0 = arm.packages();
        drive(&mut arm, Vector3::zeros(), 1.0).unwrap();
        let rate = (arm.packages() - p0) as f64;
        let hz = generation.frequency();
        assert!(
            (rate - hz).abs() < 0.1 * hz,
            "{rate} packages/s, expected {hz}"
        );
        // 10 mm/s along the TCP's y for a second moves the probe about 10 mm.
        let s0 = arm.state().unwrap();
        let s1 = drive(&mut arm, Vector3::new(0.0, 0.01, 0.0), 1.0).unwrap();
        let moved = s1.base_from_tcp.translation.vector - s0.base_from_tcp.translation.vector;
        let along = (s0.base_from_tcp.rotation.inverse() * moved).y;
        assert!(
            (along - 0.009).abs() < 0.004,
            "moved {moved:?}, {along} m along TCP y"
        );
        // Commands stop: the program's watchdog stops the arm and the driver says so.
        std::thread::sleep(Duration::from_millis(400));
        let e = arm.state().unwrap_err();
        assert!(e.to_string().contains("not running"), "{e}");
        // And it never moves on its own again: motion is refused.
        let cmd = SpeedCommand {
            twist_tcp: Twist::default(),
            linear_accel: 0.5,
            angular_accel: 1.0,
            hold: 0.1,
        };
        assert!(matches!(
            arm.speed_tcp(&cmd),
            Err(DeviceError::Fault { .. })
        ));
        drop(arm);
        let summary = emu.stop().unwrap();
        assert!(
            summary
                .program_stop
                .as_deref()
                .unwrap_or("")
                .contains("watchdog"),
            "{summary:?}"
        );
        assert_eq!(summary.watchdog_trips, 1, "{summary:?}");
    }
}

#[test]
fn a_dropped_rtde_link_and_a_protective_stop_are_reported_and_latched() {
    let _one = serial();
    let emu = Emulator::start(&scenario(), &quiet()).unwrap();
    let mut arm = UrArm::connect(&ur_config(&emu), WallClock::new()).unwrap();
    drive(&mut arm, Vector3::zeros(), 0.3).unwrap();
    emu.inject(Fault::ProtectiveStop);
    let e = drive(&mut arm, Vector3::zeros(), 1.0).unwrap_err();
    assert!(e.to_string().contains("protective stop"), "{e}");
    // Cleared on the pendant: the driver still refuses motion until it reconnects.
    emu.inject(Fault::Clear);
    std::thread::sleep(Duration::from_millis(100));
    assert!(drive(&mut arm, Vector3::zeros(), 0.2).is_err());
    drop(arm);
    // A new connection starts the program again, at rest.
    let mut arm = UrArm::connect(&ur_config(&emu), WallClock::new()).unwrap();
    let s = drive(&mut arm, Vector3::zeros(), 0.3).unwrap();
    assert!(
        s.tcp_twist_base.linear.norm() < 1e-3,
        "{:?}",
        s.tcp_twist_base
    );
    // The link drops: the driver reports it within its timeout.
    emu.inject(Fault::DropRtde);
    let t0 = Instant::now();
    let e = drive(&mut arm, Vector3::zeros(), 2.0).unwrap_err();
    // Either the reader saw the controller close the link (kept as the source), or
    // the state went stale first.
    assert!(
        matches!(
            e,
            DeviceError::Disconnected { .. } | DeviceError::Lost { .. }
        ),
        "{}",
        error_chain(&e)
    );
    assert!(
        t0.elapsed() < Duration::from_millis(500),
        "{:?}",
        t0.elapsed()
    );
    // Without inputs the program's watchdog stops the arm.
    std::thread::sleep(Duration::from_millis(300));
    let summary = emu.stop().unwrap();
    assert!(
        summary
            .program_stop
            .as_deref()
            .unwrap_or("")
            .contains("watchdog"),
        "{summary:?}"
    );
    drop(arm);
}

fn samples(ft: &mut Ft300, secs: f64) -> Vec<spinetwin_core::hal::WrenchSample> {
    let mut out = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < secs {
        ft.poll(&mut out).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    out
}

#[test]
fn the_ft300_streams_over_the_urcap_socket_and_the_serial_line_and_zeroes() {
    let _one = serial();
    let emu = Emulator::start(
        &scenario(),
        &EmulatorConfig {
            render: false,
            ..EmulatorConfig::default()
        },
    )
    .unwrap();
    let links = [
        FtLink::Urcap {
            host: "127.0.0.1".into(),
            port: emu.ports().urcap,
        },
        FtLink::Serial {
            path: emu.ports().ft_serial.clone().unwrap(),
        },
    ];
    for link in links {
        let mut ft = Ft300::connect(&link, mounting(), WallClock::new()).unwrap();
        let s = samples(&mut ft, 0.6);
        assert!(
            s.len() > 40,
            "{} samples in 0.6 s over {link:?} (100 Hz)",
            s.len()
        );
        ft.zero_bias().unwrap();
        let z = samples(&mut ft, 0.3);
        // Out of contact: after zeroing only noise is left.
        let mean_fz = z.iter().map(|w| w.wrench_tcp.force.z).sum::<f64>() / z.len() as f64;
        assert!(
            mean_fz.abs() < 0.2,
            "{mean_fz} N after zeroing over {link:?}"
        );
        let (stats, _) = ft.stats();
        assert_eq!(stats.rejected, 0, "{stats:?}");
        // A corrupted stream: frames are thrown away and counted, none passed on.
        emu.inject(Fault::CorruptFt);
        std::thread::sleep(Duration::from_millis(100));
        let _ = samples(&mut ft, 0.05);
        let bad = samples(&mut ft, 0.3);
        let (stats, why) = ft.stats();
        assert!(bad.is_empty(), "{} corrupted samples passed on", bad.len());
        assert!(stats.rejected > 10, "{stats:?}");
        assert!(why.is_some());
        emu.inject(Fault::Clear);
        std::thread::sleep(Duration::from_millis(100));
    }
    emu.stop().unwrap();
}

/// Every frame a source delivers in `secs`.
fn frames_for(
    frames: &mut spinetwin_hw::frames::LiveFrames,
    secs: f64,
) -> Vec<spinetwin_core::hal::UltrasoundFrame> {
    let mut got = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < secs {
        frames.poll(&mut got).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    got
}

#[test]
fn rendered_frames_arrive_over_openigtlink() {
    let _one = serial();
    let emu = Emulator::start(
        &scenario(),
        &EmulatorConfig {
            render: true,
            ..quiet()
        },
    )
    .unwrap();
    let mut frames = spinetwin_hw::frames::igtl::connect(
        "127.0.0.1",
        emu.ports().igtl,
        (640, 480),
        WallClock::new(),
        0.5,
    )
    .unwrap();
    let got = frames_for(&mut frames, 1.5);
    assert!(got.len() >= 10, "{} frames in 1.5 s (10 fps)", got.len());
    assert!(got.iter().all(|f| f.width() == 640 && f.height() == 480));
    // The emulator stamps each header with the frame's acquisition (Unix time, as
    // PLUS does): the frame's time is that stamp, before its arrival by the render
    // and send delay, not the configured 0.5 s fallback.
    let stats = frames.stats();
    assert_eq!(stats.stamped_by_sender, stats.frames, "{stats:?}");
    assert_eq!(stats.stamped_on_arrival, 0, "{stats:?}");
    for f in &got {
        let delay = f.arrived_t.unwrap() - f.t;
        assert!(
            (0.0..0.2).contains(&delay),
            "{delay} s from acquisition to arrival"
        );
    }
    // Frames of the wrong size are rejected with a reason, not passed on.
    drop(frames);
    let mut small = spinetwin_hw::frames::igtl::connect(
        "127.0.0.1",
        emu.ports().igtl,
        (320, 240),
        WallClock::new(),
        0.0,
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let mut none = Vec::new();
    small.poll(&mut none).unwrap();
    assert!(none.is_empty());
    let stats = small.stats();
    assert!(
        stats
            .rejected
            .keys()
            .any(|k| k.contains("expected 320x240")),
        "{stats:?}"
    );
    emu.stop().unwrap();
}

#[test]
fn rendered_frames_arrive_over_the_sonoptek_websocket() {
    let _one = serial();
    let emu = Emulator::start(
        &scenario(),
        &EmulatorConfig {
            render: true,
            ..quiet()
        },
    )
    .unwrap();
    let mut frames = spinetwin_hw::frames::sonoptek::connect(
        "127.0.0.1",
        emu.ports().sonoptek,
        (640, 480),
        2,
        WallClock::new(),
        0.03,
    )
    .unwrap();
    let got = frames_for(&mut frames, 1.5);
    assert!(got.len() >= 10, "{} frames in 1.5 s (10 fps)", got.len());
    let stats = frames.stats();
    // No timestamp in the stream: arrival less the configured latency, both kept.
    assert_eq!(stats.stamped_on_arrival, stats.frames, "{stats:?}");
    assert!(
        got.iter()
            .all(|f| (f.arrived_t.unwrap() - f.t - 0.03).abs() < 1e-9)
    );
    assert_eq!(stats.last_header.as_ref().map(Vec::len), Some(129));
    assert!(stats.last_header.unwrap().starts_with(b"STWN"));
    assert_eq!(stats.last_note.as_deref(), Some("ready to stream"));
    assert!(got.iter().all(|f| f.width() == 640 && f.height() == 480));
    drop(frames);
    emu.stop().unwrap();
}
