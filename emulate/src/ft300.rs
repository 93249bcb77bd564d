//! The FT300 on its serial line as Robotiq documents it: it streams after power-up;
//! a run of 0xFF bytes (the jam signal) stops the stream; while it does not stream it
//! answers Modbus reads of its identity registers and the stream start (with its
//! echo); while it streams it ignores requests.

use spinetwin_protocols::ft300::modbus::{
    REGISTER_FIRMWARE, REGISTER_SERIAL, REGISTER_YEAR, Request, next_request, read_reply,
    start_echo,
};
use std::io::{Read, Write};

/// Bytes of 0xFF in a row that count as the jam signal.
const JAM: usize = 8;

/// The emulated sensor's line state.
#[derive(Debug)]
pub struct SerialSensor {
    /// Whether it streams frames.
    pub streaming: bool,
    input: Vec<u8>,
    ff_run: usize,
    /// Requests answered.
    pub answered: u64,
    /// Requests ignored because it was streaming.
    pub ignored: u64,
}

impl SerialSensor {
    /// A sensor just powered up: streaming.
    pub fn powered_up() -> Self {
        Self {
            streaming: true,
            input: Vec::new(),
            ff_run: 0,
            answered: 0,
            ignored: 0,
        }
    }

    fn register(addr: u16) -> u16 {
        // Firmware "FTS-3.0.5", serial "FTS-0042", made in 2019.
        match addr {
            a if a == REGISTER_FIRMWARE => u16::from_be_bytes(*b"FT"),
            a if a == REGISTER_FIRMWARE + 1 => u16::from_be_bytes([b'S', 3]),
            a if a == REGISTER_FIRMWARE + 2 => 5,
            a if a == REGISTER_SERIAL => u16::from_be_bytes(*b"FT"),
            a if a == REGISTER_SERIAL + 1 => u16::from_be_bytes([b'S', 0]),
            a if a == REGISTER_SERIAL + 2 => 42,
            a if a == REGISTER_YEAR => 2019,
            _ => 0,
        }
    }

    /// Read what the driver wrote and answer it.
    pub fn serve(&mut self, line: &mut (impl Read + Write)) {
        let mut buf = [0u8; 256];
        let Ok(n) = line.read(&mut buf) else { return };
        for &b in &buf[..n] {
            self.ff_run = if b == 0xFF { self.ff_run + 1 } else { 0 };
            if self.ff_run >= JAM {
                self.streaming = false;
                self.input.clear();
                continue;
            }
            if b != 0xFF {
                self.input.push(b);
            }
        }
        loop {
            let (req, used) = next_request(&self.input);
            self.input.drain(..used);
            let Some(req) = req else { break };
            if self.streaming {
                self.ignored += 1;
                continue;
            }
            self.answered += 1;
            let reply = match req {
                Request::Read { base, count } => {
                    let regs: Vec<u16> = (base..base.saturating_add(count))
                        .map(Self::register)
                        .collect();
                    read_reply(&regs)
                }
                Request::StartStream => {
                    self.streaming = true;
                    start_echo()
                }
            };
            let _ = line.write_all(&reply);
        }
        if self.input.len() > 4096 {
            self.input.drain(..2048);
        }
    }
}
