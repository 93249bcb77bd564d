//! The FT300's Modbus RTU stream: after the start command the sensor sends 16-byte
//! frames, `0x20 0x4E`, six little-endian `i16` (Fx, Fy, Fz in 1/100 N, Mx, My, Mz in
//! 1/1000 N m), and the Modbus CRC-16 of the first 14 bytes, low byte first.
//! [`StreamDecoder`] finds frames in any byte stream, checks their CRC and
//! resynchronises after noise, counting what it threw away.

/// Frame length (bytes).
pub const FRAME_LEN: usize = 16;
/// The two bytes a frame starts with.
pub const SYNC: [u8; 2] = [0x20, 0x4E];
/// The sensor's Modbus slave address.
pub const SLAVE: u8 = 9;
/// The register that starts the stream.
pub const STREAM_REGISTER: u16 = 410;
/// The value written to it.
pub const STREAM_VALUE: u16 = 0x0200;

/// Modbus RTU CRC-16 (polynomial 0xA001 reflected, initial 0xFFFF).
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xA001
            } else {
                crc >> 1
            };
        }
    }
    crc
}

/// The Modbus request that starts streaming: write one register (function 0x10) at
/// 410 with 0x0200, to slave 9, CRC appended.
pub fn start_stream_command() -> Vec<u8> {
    let [rh, rl] = STREAM_REGISTER.to_be_bytes();
    let [vh, vl] = STREAM_VALUE.to_be_bytes();
    let mut b = vec![SLAVE, 0x10, rh, rl, 0x00, 0x01, 0x02, vh, vl];
    let crc = crc16(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

/// What stops the stream: a run of 0xFF bytes.
pub fn stop_stream_command() -> Vec<u8> {
    vec![0xFF; 50]
}

/// A wrench in sensor units converted: forces (N), torques (N m), sensor frame.
pub type Wrench6 = [f64; 6];

/// One frame's six values scaled to N and N m.
pub fn frame_wrench(raw: [i16; 6]) -> Wrench6 {
    std::array::from_fn(|i| f64::from(raw[i]) / if i < 3 { 100.0 } else { 1000.0 })
}

/// Encode a frame (for the emulator): values in N and N m, saturated to what an `i16`
/// holds (±327 N, ±32 N m).
pub fn encode_frame(w: &Wrench6) -> [u8; FRAME_LEN] {
    let mut b = [0u8; FRAME_LEN];
    b[..2].copy_from_slice(&SYNC);
    for (i, v) in w.iter().enumerate() {
        let scale = if i < 3 { 100.0 } else { 1000.0 };
        let raw = (v * scale)
            .round()
            .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        b[2 + 2 * i..4 + 2 * i].copy_from_slice(&raw.to_le_bytes());
    }
    let crc = crc16(&b[..14]);
    b[14..].copy_from_slice(&crc.to_le_bytes());
    b
}

/// What the decoder threw away.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Frames decoded.
    pub frames: u64,
    /// Candidate frames (sync found) whose CRC failed.
    pub crc_errors: u64,
    /// Bytes skipped while looking for a frame.
    pub skipped_bytes: u64,
}

/// Finds CRC-checked frames in a byte stream.
#[derive(Debug, Default)]
pub struct StreamDecoder {
    buf: Vec<u8>,
    stats: StreamStats,
}

impl StreamDecoder {
    /// A decoder with nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts so far.
    pub fn stats(&self) -> StreamStats {
        self.stats
    }

    /// Feed received bytes; append each good frame's raw values to `out`.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<[i16; 6]>) {
        self.buf.extend_from_slice(bytes);
        let mut at = 0;
        loop {
            // Find the next sync pair.
            let Some(off) = self.buf[at..].windows(2).position(|w| w == SYNC) else {
                // Keep a trailing 0x20: it may start a frame.
                let keep = usize::from(self.buf.last() == Some(&SYNC[0]));
                let drop = (self.buf.len() - keep).max(at);
                self.stats.skipped_bytes += (drop - at) as u64;
                at = drop;
                break;
            };
            self.stats.skipped_bytes += off as u64;
            at += off;
            if self.buf.len() - at < FRAME_LEN {
                break;
            }
            let f = &self.buf[at..at + FRAME_LEN];
            let crc = u16::from_le_bytes([f[14], f[15]]);
            if crc16(&f[..14]) == crc {
                out.push(std::array::from_fn(|i| {
                    i16::from_le_bytes([f[2 + 2 * i], f[3 + 2 * i]])
                }));
                self.stats.frames += 1;
                at += FRAME_LEN;
            } else {
                // Not a frame after all: step past this sync byte and look again.
                self.stats.crc_errors += 1;
                self.stats.skipped_bytes += 1;
                at += 1;
            }
        }
        self.buf.drain(..at);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_crc_is_modbus_and_the_start_command_is_the_documented_one() {
        // The Modbus check value of "123456789" is 0x4B37.
        assert_eq!(crc16(b"123456789"), 0x4B37);
        let c = start_stream_command();
        assert_eq!(&c[..9], &[9, 0x10, 0x01, 0x9A, 0, 1, 2, 0x02, 0x00]);
        assert_eq!(
            crc16(&c),
            0,
            "a message with its CRC appended checks to zero"
        );
    }

    #[test]
    fn frames_come_through_noise_and_splits() {
        let w = [1.5, -2.25, 15.0, 0.123, -0.8, 0.0];
        let f = encode_frame(&w);
        let mut stream = vec![0x20, 0x20, 0x4E, 0x01, 0xFF]; // noise with a false sync
        stream.extend_from_slice(&f);
        stream.extend_from_slice(&f);
        let mut bad = f;
        bad[5] ^= 0x10; // a corrupted frame
        stream.extend_from_slice(&bad);
        stream.extend_from_slice(&f);
        for split in 0..stream.len() {
            let mut d = StreamDecoder::new();
            let mut out = Vec::new();
            d.push(&stream[..split], &mut out);
            d.push(&stream[split..], &mut out);
            assert_eq!(out.len(), 3, "split at {split}: {:?}", d.stats());
            for raw in &out {
                let got = frame_wrench(*raw);
                for (g, e) in got.iter().zip(&w) {
                    assert!((g - e).abs() < 6e-3, "{got:?}");
                }
            }
            assert!(d.stats().crc_errors >= 1, "{:?}", d.stats());
        }
    }

    #[test]
    fn out_of_range_values_saturate() {
        let mut out = Vec::new();
        let mut d = StreamDecoder::new();
        d.push(&encode_frame(&[1e6, -1e6, 0.0, 99.0, 0.0, 0.0]), &mut out);
        assert_eq!(out[0][0], i16::MAX);
        assert_eq!(out[0][1], i16::MIN);
        assert_eq!(out[0][3], i16::MAX);
    }
}
