//! The Robotiq FT300 model: sensor frame, bias, noise, 100 Hz sampling and injected
//! faults; and the driver side that turns raw readings into TCP-frame wrenches.

use crate::config::{Fault, FaultKind, FtConfig};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use spinetwin_core::hal::{Wrench, WrenchSample};

/// Distance from the tool flange to the FT300's measuring origin (m): half its 37.5 mm height.
pub const SENSOR_ORIGIN_FROM_FLANGE: f64 = 0.01875;

/// `tcp_from_sensor`: the sensor frame in the TCP frame, for a TCP `tcp_offset` along the
/// flange z axis and the sensor turned by `mount_yaw_deg` about that axis.
pub fn tcp_from_sensor(tcp_offset: f64, mount_yaw_deg: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, SENSOR_ORIGIN_FROM_FLANGE - tcp_offset),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), mount_yaw_deg.to_radians()),
    )
}

/// A wrench at the TCP (TCP frame) expressed at the sensor origin in the sensor frame.
pub fn sensor_from_tcp_wrench(tcp_from_sensor: &Isometry3<f64>, w: &Wrench) -> Wrench {
    let r = tcp_from_sensor.translation.vector; // sensor origin in TCP coordinates
    let moment_at_sensor = w.torque + (-r).cross(&w.force);
    let rot = tcp_from_sensor.rotation.inverse();
    Wrench {
        force: rot * w.force,
        torque: rot * moment_at_sensor,
    }
}

/// The inverse: a sensor-frame wrench at the sensor origin, expressed at the TCP.
pub fn tcp_from_sensor_wrench(tcp_from_sensor: &Isometry3<f64>, w: &Wrench) -> Wrench {
    let force = tcp_from_sensor.rotation * w.force;
    let moment_at_sensor = tcp_from_sensor.rotation * w.torque;
    let r = tcp_from_sensor.translation.vector;
    Wrench {
        force,
        torque: moment_at_sensor + r.cross(&force),
    }
}

/// How long raw readings are kept for zeroing (s).
const RECENT_S: f64 = 0.5;
/// The window a zero is averaged over (s), as on the hardware driver.
pub const BIAS_WINDOW_S: f64 = 0.2;

/// The simulated sensor and its driver.
#[derive(Clone, Debug)]
pub struct Ft300 {
    config: FtConfig,
    faults: Vec<Fault>,
    /// When each fault took effect: the first sample at or after its `at_s`.
    took_effect: Vec<Option<f64>>,
    tcp_from_sensor: Isometry3<f64>,
    rng: ChaCha8Rng,
    bias: [f64; 6],
    zero: [f64; 6],
    last_raw: Option<Wrench>,
    /// Raw readings of the last [`RECENT_S`], for zeroing on an averaged window.
    recent: std::collections::VecDeque<(f64, [f64; 6])>,
    out: Vec<WrenchSample>,
    period: f64,
    next_t: f64,
    samples: u64,
}

fn arr(w: &Wrench) -> [f64; 6] {
    [
        w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z,
    ]
}

fn wrench(a: [f64; 6]) -> Wrench {
    Wrench {
        force: Vector3::new(a[0], a[1], a[2]),
        torque: Vector3::new(a[3], a[4], a[5]),
    }
}

impl Ft300 {
    /// A sensor with its own random stream (seeded), first sample at `t0`.
    pub fn new(config: FtConfig, faults: Vec<Fault>, tcp_offset: f64, seed: u64, t0: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut bias = [0.0; 6];
        for (i, b) in bias.iter_mut().enumerate() {
            let limit = if i < 3 { config.bias_n } else { config.bias_nm };
            *b = if limit > 0.0 {
                rng.random_range(-limit..=limit)
            } else {
                0.0
            };
        }
        Self {
            tcp_from_sensor: tcp_from_sensor(tcp_offset, config.mount_yaw_deg),
            period: 1.0 / config.rate_hz,
            next_t: t0,
            config,
            took_effect: vec![None; faults.len()],
            faults,
            rng,
            bias,
            zero: [0.0; 6],
            last_raw: None,
            recent: std::collections::VecDeque::new(),
            out: Vec::new(),
            samples: 0,
        }
    }

    /// The sampling period (s).
    pub fn period(&self) -> f64 {
        self.period
    }

    /// Time of the next sample (s).
    pub fn next_sample_time(&self) -> f64 {
        self.next_t
    }

    /// The fault of `kind` acting on the sample at `t`, if any. A fault takes effect on
    /// the first sample at or after its `at_s` (sample times carry rounding: a window
    /// of less than a period could otherwise fall between two samples) and lasts
    /// `duration_s` from there, at least that one sample.
    fn active(&mut self, kind: FaultKind, t: f64) -> Option<Fault> {
        for (f, start) in self.faults.iter().zip(self.took_effect.iter_mut()) {
            if f.kind != kind || t < f.at_s - 1e-9 {
                continue;
            }
            let s = *start.get_or_insert(t);
            if t == s || t < s + f.duration_s {
                return Some(*f);
            }
        }
        None
    }

    /// Each configured fault and when it took effect (`None`: it never came due).
    pub fn fault_log(&self) -> Vec<(Fault, Option<f64>)> {
        self.faults
            .iter()
            .copied()
            .zip(self.took_effect.iter().copied())
            .collect()
    }

    /// A raw reading (sensor frame, bias, noise and faults included) at time `t`.
    fn raw(&mut self, t: f64, true_wrench_tcp: &Wrench) -> Wrench {
        let s = sensor_from_tcp_wrench(&self.tcp_from_sensor, true_wrench_tcp);
        let mut raw = arr(&s);
        for (i, v) in raw.iter_mut().enumerate() {
            let sigma = if i < 3 {
                self.config.noise_n
            } else {
                self.config.noise_nm
            };
            let z: f64 = self.rng.sample(StandardNormal);
            *v += self.bias[i] + sigma * z;
        }
        // Faults act on the sensor's own z axis (the probe axis).
        for (f, start) in self.faults.iter().zip(self.took_effect.iter_mut()) {
            if f.kind == FaultKind::BiasDrift && t >= f.at_s - 1e-9 {
                start.get_or_insert(t);
                raw[2] += f.magnitude_n * (t - f.at_s).clamp(0.0, f.duration_s);
            }
        }
        if let Some(f) = self.active(FaultKind::Spike, t) {
            raw[2] += f.magnitude_n;
        }
        if self.active(FaultKind::Nan, t).is_some() {
            raw[2] = f64::NAN;
        }
        self.recent.push_back((t, raw));
        while self
            .recent
            .front()
            .is_some_and(|(t0, _)| *t0 < t - RECENT_S)
        {
            self.recent.pop_front();
        }
        let raw = wrench(raw);
        self.last_raw = Some(raw);
        raw
    }

    /// Take the scheduled sample at time `t` of the true load at the TCP (TCP frame).
    /// Samples the sensor would not deliver (dropouts) are not queued.
    pub fn sample(&mut self, t: f64, true_wrench_tcp: &Wrench) {
        self.next_t += self.period;
        self.samples += 1;
        let raw = self.raw(t, true_wrench_tcp);
        if self.active(FaultKind::Dropout, t).is_some() {
            return;
        }
        // Driver side: remove the zero, express at the TCP.
        let mut zeroed = arr(&raw);
        for (v, z) in zeroed.iter_mut().zip(self.zero) {
            *v -= z;
        }
        let wrench_tcp = tcp_from_sensor_wrench(&self.tcp_from_sensor, &wrench(zeroed));
        self.out.push(WrenchSample { t, wrench_tcp });
    }

    /// Zero the sensor on a reading taken now (before contact).
    pub fn zero_on(&mut self, t: f64, true_wrench_tcp: &Wrench) {
        self.raw(t, true_wrench_tcp);
        self.zero_bias();
    }

    /// Zero the sensor at time `t` on the mean of the raw readings of the last
    /// [`BIAS_WINDOW_S`], as the hardware driver does; on a reading taken now where
    /// fewer than five came in that window.
    pub fn zero_on_window(&mut self, t: f64, true_wrench_tcp: &Wrench) {
        let window: Vec<[f64; 6]> = self
            .recent
            .iter()
            .filter(|(ti, r)| *ti >= t - BIAS_WINDOW_S && r.iter().all(|v| v.is_finite()))
            .map(|(_, r)| *r)
            .collect();
        if window.len() < 5 {
            self.zero_on(t, true_wrench_tcp);
            return;
        }
        let n = window.len() as f64;
        self.zero = std::array::from_fn(|i| window.iter().map(|w| w[i]).sum::<f64>() / n);
    }

    /// Take the latest raw reading as the zero (before contact).
    pub fn zero_bias(&mut self) {
        if let Some(r) = self.last_raw {
            let a = arr(&r);
            if a.iter().all(|v| v.is_finite()) {
                self.zero = a;
            }
        }
    }

    /// Drain the queued samples into `out`.
    pub fn drain(&mut self, out: &mut Vec<WrenchSample>) {
        out.append(&mut self.out);
    }

    /// Samples taken so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The configuration.
    pub fn config(&self) -> &FtConfig {
        &self.config
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> FtConfig {
        FtConfig {
            noise_n: 0.0,
            noise_nm: 0.0,
            bias_n: 0.0,
            bias_nm: 0.0,
            ..FtConfig::default()
        }
    }

    fn load() -> Wrench {
        Wrench {
            force: Vector3::new(1.0, -2.0, 15.0),
            torque: Vector3::new(0.3, -0.1, 0.02),
        }
    }

    #[test]
    fn frame_conversions_round_trip() {
        let t = tcp_from_sensor(0.315, 90.0);
        let s = sensor_from_tcp_wrench(&t, &load());
        // Turned 90 degrees: the sensor sees the TCP's x force on its -y axis ...
        assert!((s.force.y + 1.0).abs() < 1e-12 && (s.force.z - 15.0).abs() < 1e-12);
        // ... and a lateral force 0.296 m below it adds a moment.
        assert!((s.torque - load().torque).norm() > 0.1);
        let back = tcp_from_sensor_wrench(&t, &s);
        assert!(
            (back.force - load().force).norm() < 1e-12
                && (back.torque - load().torque).norm() < 1e-12
        );
    }

    #[test]
    fn samples_at_its_rate_and_zeroes_its_bias() {
        let cfg = FtConfig {
            noise_n: 0.0,
            noise_nm: 0.0,
            ..FtConfig::default()
        };
        let mut ft = Ft300::new(cfg, vec![], 0.315, 7, 0.0);
        let mut out = Vec::new();
        ft.sample(0.0, &Wrench::default());
        ft.drain(&mut out);
        assert!(
            out[0].wrench_tcp.force.norm() > 0.01,
            "a random bias before zeroing"
        );
        ft.zero_bias();
        ft.sample(0.01, &load());
        out.clear();
        ft.drain(&mut out);
        assert!(
            (out[0].wrench_tcp.force - load().force).norm() < 1e-9,
            "bias removed"
        );
        assert!((ft.next_sample_time() - 0.02).abs() < 1e-12, "100 Hz");
    }

    #[test]
    fn noise_has_the_configured_spread_and_is_seeded() {
        let cfg = FtConfig {
            bias_n: 0.0,
            bias_nm: 0.0,
            ..FtConfig::default()
        };
        let run = |seed| {
            let mut ft = Ft300::new(cfg, vec![], 0.315, seed, 0.0);
            let mut out = Vec::new();
            for i in 0..4000 {
                ft.sample(i as f64 * 0.01, &Wrench::default());
            }
            ft.drain(&mut out);
            out.iter()
                .map(|s| s.wrench_tcp.force.z)
                .collect::<Vec<f64>>()
        };
        let a = run(1);
        let sd = (a.iter().map(|v| v * v).sum::<f64>() / a.len() as f64).sqrt();
        assert!((sd - 0.1).abs() < 0.01, "{sd}");
        assert_eq!(a, run(1), "same seed, same samples");
        assert_ne!(a, run(2));
    }

    #[test]
    fn injected_faults() {
        let faults = vec![
            Fault {
                kind: FaultKind::Spike,
                at_s: 0.10,
                duration_s: 0.0,
                magnitude_n: 40.0,
            },
            Fault {
                kind: FaultKind::Dropout,
                at_s: 0.20,
                duration_s: 0.05,
                magnitude_n: 0.0,
            },
            Fault {
                kind: FaultKind::Nan,
                at_s: 0.30,
                duration_s: 0.0,
                magnitude_n: 0.0,
            },
            Fault {
                kind: FaultKind::BiasDrift,
                at_s: 0.40,
                duration_s: 0.1,
                magnitude_n: 10.0,
            },
        ];
        let mut ft = Ft300::new(quiet(), faults, 0.315, 1, 0.0);
        let mut out = Vec::new();
        for i in 0..60 {
            ft.sample(i as f64 * 0.01, &Wrench::default());
        }
        ft.drain(&mut out);
        let at = |t: f64| {
            out.iter()
                .find(|s| (s.t - t).abs() < 1e-9)
                .map(|s| s.wrench_tcp.force.z)
        };
        assert_eq!(at(0.10), Some(40.0), "one spiked sample");
        assert_eq!(at(0.11), Some(0.0));
        assert_eq!(at(0.20), None, "dropped");
        assert_eq!(at(0.24), None);
        assert_eq!(at(0.25), Some(0.0), "back after 50 ms");
        assert!(at(0.30).unwrap().is_nan());
        assert!((at(0.45).unwrap() - 0.5).abs() < 1e-9, "drifting at 10 N/s");
        assert!(
            (at(0.59).unwrap() - 1.0).abs() < 1e-9,
            "drift stops after its duration"
        );
        assert_eq!(out.len(), 55);
        let log = ft.fault_log();
        assert!(
            log.iter()
                .all(|(f, t)| t.is_some_and(|t| (t - f.at_s).abs() < 1e-9))
        );
    }

    #[test]
    fn a_one_sample_fault_fires_on_the_first_sample_at_or_after_its_time() {
        // Sample times accumulated in steps of 1/100 s carry rounding; a spike at 6.0 s
        // once fell between two of them and never fired.
        for at_s in [6.0, 6.004, 0.1 + 0.2, 5.999_999_999] {
            let f = Fault {
                kind: FaultKind::Spike,
                at_s,
                duration_s: 0.0,
                magnitude_n: 40.0,
            };
            let mut ft = Ft300::new(quiet(), vec![f], 0.315, 1, 0.0);
            let mut out = Vec::new();
            while ft.next_sample_time() < 7.0 {
                let t = ft.next_sample_time();
                ft.sample(t, &Wrench::default());
            }
            ft.drain(&mut out);
            let spiked: Vec<f64> = out
                .iter()
                .filter(|s| s.wrench_tcp.force.z > 20.0)
                .map(|s| s.t)
                .collect();
            assert_eq!(spiked.len(), 1, "{at_s}: {spiked:?}");
            assert!(
                spiked[0] >= at_s - 1e-9 && spiked[0] < at_s + 0.01,
                "{at_s}: {spiked:?}"
            );
            assert_eq!(ft.fault_log()[0].1, Some(spiked[0]));
        }
    }
}
