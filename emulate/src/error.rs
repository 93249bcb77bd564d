//! Errors of the protocol emulators.

use spinetwin_sim::error::SimError;

/// The emulators could not start, or stopped badly.
#[derive(Debug, thiserror::Error)]
pub enum EmulateError {
    /// The twin behind them could not be built.
    #[error("emulator: building the twin")]
    Sim(#[from] SimError),
    /// A port or socket could not be set up.
    #[error("emulator: {what}")]
    Io {
        /// What was being set up.
        what: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The FT300's pseudo-terminal could not be set up.
    #[error("emulator: {what}")]
    Serial {
        /// What was being set up.
        what: String,
        /// The serial port error.
        #[source]
        source: serialport::Error,
    },
    /// The emulator's thread ended without a result.
    #[error("emulator: {detail}")]
    Thread {
        /// What happened.
        detail: String,
    },
}
