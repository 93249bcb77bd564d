//! RTDE protocol version 2 messages, both directions: what a client sends
//! ([`Request`]) and what the controller sends ([`Reply`]). The type byte is shared by a
//! request and its reply, so the direction decides how a package is read.

use super::wire::{Package, encode};

/// Package type bytes.
pub mod kind {
    /// Request protocol version / its reply.
    pub const PROTOCOL_VERSION: u8 = b'V';
    /// Get controller version / its reply.
    pub const CONTROLLER_VERSION: u8 = b'v';
    /// Text message.
    pub const TEXT: u8 = b'M';
    /// Setup outputs / the output recipe.
    pub const SETUP_OUTPUTS: u8 = b'O';
    /// Setup inputs / the input recipe.
    pub const SETUP_INPUTS: u8 = b'I';
    /// Start streaming.
    pub const START: u8 = b'S';
    /// Pause streaming.
    pub const PAUSE: u8 = b'P';
    /// Data package.
    pub const DATA: u8 = b'U';
}

/// Why a package is not a valid message.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MessageError {
    /// The type byte is not one this side receives.
    #[error("unexpected RTDE package type {kind:#04x} ({})", char::from(*kind))]
    UnknownKind {
        /// The type byte.
        kind: u8,
    },
    /// The payload is too short or too long for the type.
    #[error("RTDE `{}` package of {len} bytes: {expected}", char::from(*kind))]
    BadLength {
        /// The type byte.
        kind: u8,
        /// Payload length.
        len: usize,
        /// What the type needs.
        expected: &'static str,
    },
    /// Text that is not UTF-8 (names, types, messages are ASCII).
    #[error("RTDE `{}` package holds text that is not UTF-8", char::from(*kind))]
    NotText {
        /// The type byte.
        kind: u8,
    },
    /// A frequency that is not a positive finite number.
    #[error("RTDE output frequency {hz} is not a positive number")]
    BadFrequency {
        /// The value sent.
        hz: f64,
    },
    /// The message does not fit one package.
    #[error("RTDE message of {len} bytes does not fit one package")]
    TooLong {
        /// Payload length.
        len: usize,
    },
}

/// A text message (protocol 2 layout: length-prefixed message and source, a level).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Text {
    /// The message.
    pub message: String,
    /// Who sent it.
    pub source: String,
    /// 0 exception, 1 error, 2 warning, 3 info.
    pub level: u8,
}

/// What a client sends.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// Ask for a protocol version.
    ProtocolVersion(u16),
    /// Ask for the controller's version.
    ControllerVersion,
    /// Subscribe to outputs at a rate.
    SetupOutputs {
        /// Rate (Hz).
        frequency: f64,
        /// Variable names.
        names: Vec<String>,
    },
    /// Declare the inputs this client will write.
    SetupInputs {
        /// Variable names.
        names: Vec<String>,
    },
    /// Start the data stream.
    Start,
    /// Pause it.
    Pause,
    /// Input values for a recipe.
    Data {
        /// Input recipe id.
        recipe: u8,
        /// The values, encoded by the recipe.
        values: Vec<u8>,
    },
    /// A message for the controller's log.
    Text(Text),
}

/// What the controller sends.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Reply {
    /// Whether the asked protocol version is accepted.
    ProtocolVersion(bool),
    /// Major, minor, bugfix, build.
    ControllerVersion([u32; 4]),
    /// The output recipe: id and one type name per variable (`NOT_FOUND` for unknown).
    OutputRecipe {
        /// Recipe id.
        recipe: u8,
        /// Type names.
        types: Vec<String>,
    },
    /// The input recipe: id and types (`IN_USE` where another client holds it).
    InputRecipe {
        /// Recipe id (0 when refused).
        recipe: u8,
        /// Type names.
        types: Vec<String>,
    },
    /// Whether streaming started.
    Start(bool),
    /// Whether streaming paused.
    Pause(bool),
    /// Output values for a recipe.
    Data {
        /// Output recipe id.
        recipe: u8,
        /// The values, encoded by the recipe.
        values: Vec<u8>,
    },
    /// A message from the controller.
    Text(Text),
}

fn text(kind: u8, b: &[u8]) -> Result<String, MessageError> {
    String::from_utf8(b.to_vec()).map_err(|_| MessageError::NotText { kind })
}

/// A comma-separated list; empty entries (a trailing comma, as some clients send) are
/// dropped.
fn names(kind: u8, b: &[u8]) -> Result<Vec<String>, MessageError> {
    let s = text(kind, b)?;
    Ok(s.split(',')
        .map(|n| n.trim().to_owned())
        .filter(|n| !n.is_empty())
        .collect())
}

fn bad(kind: u8, len: usize, expected: &'static str) -> MessageError {
    MessageError::BadLength {
        kind,
        len,
        expected,
    }
}

fn decode_text(p: &[u8]) -> Result<Text, MessageError> {
    let k = kind::TEXT;
    let expected = "message length, message, source length, source, level";
    let (&n, rest) = p.split_first().ok_or(bad(k, p.len(), expected))?;
    let n = usize::from(n);
    if rest.len() < n + 1 {
        return Err(bad(k, p.len(), expected));
    }
    let (msg, rest) = rest.split_at(n);
    let (&m, rest) = rest.split_first().ok_or(bad(k, p.len(), expected))?;
    let m = usize::from(m);
    if rest.len() != m + 1 {
        return Err(bad(k, p.len(), expected));
    }
    // A controller's text is a log line, not a name: bytes that are not UTF-8 (a
    // URCap's Latin-1, say) are kept as replacement characters, never a dead link.
    Ok(Text {
        message: String::from_utf8_lossy(msg).into_owned(),
        source: String::from_utf8_lossy(&rest[..m]).into_owned(),
        level: rest[m],
    })
}

fn encode_text(t: &Text) -> Vec<u8> {
    let msg = &t.message.as_bytes()[..t.message.len().min(255)];
    let src = &t.source.as_bytes()[..t.source.len().min(255)];
    let mut p = vec![msg.len() as u8];
    p.extend_from_slice(msg);
    p.push(src.len() as u8);
    p.extend_from_slice(src);
    p.push(t.level);
    p
}

fn flag(kind: u8, p: &[u8]) -> Result<bool, MessageError> {
    match p {
        [b] => Ok(*b != 0),
        _ => Err(bad(kind, p.len(), "one byte")),
    }
}

fn empty(kind: u8, p: &[u8]) -> Result<(), MessageError> {
    if p.is_empty() {
        Ok(())
    } else {
        Err(bad(kind, p.len(), "no payload"))
    }
}

fn recipe_and_rest(kind: u8, p: &[u8]) -> Result<(u8, &[u8]), MessageError> {
    p.split_first()
        .map(|(r, rest)| (*r, rest))
        .ok_or(bad(kind, 0, "a recipe id"))
}

fn package(kind: u8, payload: Vec<u8>) -> Result<Vec<u8>, MessageError> {
    let len = payload.len();
    encode(kind, &payload).ok_or(MessageError::TooLong { len })
}

impl Request {
    /// Read a package a client sent.
    pub fn decode(p: &Package) -> Result<Self, MessageError> {
        let b = &p.payload[..];
        Ok(match p.kind {
            kind::PROTOCOL_VERSION => match b {
                [h, l] => Self::ProtocolVersion(u16::from_be_bytes([*h, *l])),
                _ => return Err(bad(p.kind, b.len(), "a u16 version")),
            },
            kind::CONTROLLER_VERSION => {
                empty(p.kind, b)?;
                Self::ControllerVersion
            }
            kind::SETUP_OUTPUTS => {
                if b.len() < 8 {
                    return Err(bad(p.kind, b.len(), "a f64 frequency and names"));
                }
                let mut f = [0; 8];
                f.copy_from_slice(&b[..8]);
                let frequency = f64::from_be_bytes(f);
                if !(frequency.is_finite() && frequency > 0.0) {
                    return Err(MessageError::BadFrequency { hz: frequency });
                }
                Self::SetupOutputs {
                    frequency,
                    names: names(p.kind, &b[8..])?,
                }
            }
            kind::SETUP_INPUTS => Self::SetupInputs {
                names: names(p.kind, b)?,
            },
            kind::START => {
                empty(p.kind, b)?;
                Self::Start
            }
            kind::PAUSE => {
                empty(p.kind, b)?;
                Self::Pause
            }
            kind::DATA => {
                let (recipe, rest) = recipe_and_rest(p.kind, b)?;
                Self::Data {
                    recipe,
                    values: rest.to_vec(),
                }
            }
            kind::TEXT => Self::Text(decode_text(b)?),
            k => return Err(MessageError::UnknownKind { kind: k }),
        })
    }

    /// The package bytes.
    pub fn encode(&self) -> Result<Vec<u8>, MessageError> {
        let (k, payload) = match self {
            Self::ProtocolVersion(v) => (kind::PROTOCOL_VERSION, v.to_be_bytes().to_vec()),
            Self::ControllerVersion => (kind::CONTROLLER_VERSION, Vec::new()),
            Self::SetupOutputs { frequency, names } => {
                let mut p = frequency.to_be_bytes().to_vec();
                p.extend_from_slice(names.join(",").as_bytes());
                (kind::SETUP_OUTPUTS, p)
            }
            Self::SetupInputs { names } => (kind::SETUP_INPUTS, names.join(",").into_bytes()),
            Self::Start => (kind::START, Vec::new()),
            Self::Pause => (kind::PAUSE, Vec::new()),
            Self::Data { recipe, values } => {
                let mut p = vec![*recipe];
                p.extend_from_slice(values);
                (kind::DATA, p)
            }
            Self::Text(t) => (kind::TEXT, encode_text(t)),
        };
        package(k, payload)
    }
}

impl Reply {
    /// Read a package the controller sent.
    pub fn decode(p: &Package) -> Result<Self, MessageError> {
        let b = &p.payload[..];
        Ok(match p.kind {
            kind::PROTOCOL_VERSION => Self::ProtocolVersion(flag(p.kind, b)?),
            kind::CONTROLLER_VERSION => {
                if b.len() != 16 {
                    return Err(bad(p.kind, b.len(), "four u32"));
                }
                let mut v = [0u32; 4];
                for (i, c) in b.chunks_exact(4).enumerate() {
                    v[i] = u32::from_be_bytes([c[0], c[1], c[2], c[3]]);
                }
                Self::ControllerVersion(v)
            }
            kind::SETUP_OUTPUTS => {
                let (recipe, rest) = recipe_and_rest(p.kind, b)?;
                Self::OutputRecipe {
                    recipe,
                    types: names(p.kind, rest)?,
                }
            }
            kind::SETUP_INPUTS => {
                let (recipe, rest) = recipe_and_rest(p.kind, b)?;
                Self::InputRecipe {
                    recipe,
                    types: names(p.kind, rest)?,
                }
            }
            kind::START => Self::Start(flag(p.kind, b)?),
            kind::PAUSE => Self::Pause(flag(p.kind, b)?),
            kind::DATA => {
                let (recipe, rest) = recipe_and_rest(p.kind, b)?;
                Self::Data {
                    recipe,
                    values: rest.to_vec(),
                }
            }
            kind::TEXT => Self::Text(decode_text(b)?),
            k => return Err(MessageError::UnknownKind { kind: k }),
        })
    }

    /// The package bytes.
    pub fn encode(&self) -> Result<Vec<u8>, MessageError> {
        let (k, payload) = match self {
            Self::ProtocolVersion(ok) => (kind::PROTOCOL_VERSION, vec![u8::from(*ok)]),
            Self::ControllerVersion(v) => (
                kind::CONTROLLER_VERSION,
                v.iter().flat_map(|x| x.to_be_bytes()).collect(),
            ),
            Self::OutputRecipe { recipe, types } => {
                let mut p = vec![*recipe];
                p.extend_from_slice(types.join(",").as_bytes());
                (kind::SETUP_OUTPUTS, p)
            }
            Self::InputRecipe { recipe, types } => {
                let mut p = vec![*recipe];
                p.extend_from_slice(types.join(",").as_bytes());
                (kind::SETUP_INPUTS, p)
            }
            Self::Start(ok) => (kind::START, vec![u8::from(*ok)]),
            Self::Pause(ok) => (kind::PAUSE, vec![u8::from(*ok)]),
            Self::Data { recipe, values } => {
                let mut p = vec![*recipe];
                p.extend_from_slice(values);
                (kind::DATA, p)
            }
            Self::Text(t) => (kind::TEXT, encode_text(t)),
        };
        package(k, payload)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::super::wire::Deframer;
    use super::*;

    fn one(bytes: &[u8]) -> Package {
        let mut d = Deframer::new();
        d.push(bytes);
        d.next_package().unwrap().unwrap()
    }

    #[test]
    fn every_request_and_reply_survives_encoding() {
        let text = Text {
            message: "hello".into(),
            source: "spinetwin".into(),
            level: 3,
        };
        let requests = [
            Request::ProtocolVersion(2),
            Request::ControllerVersion,
            Request::SetupOutputs {
                frequency: 500.0,
                names: vec!["timestamp".into(), "actual_q".into()],
            },
            Request::SetupInputs {
                names: vec!["input_int_register_24".into()],
            },
            Request::Start,
            Request::Pause,
            Request::Data {
                recipe: 1,
                values: vec![1, 2, 3],
            },
            Request::Text(text.clone()),
        ];
        for r in requests {
            assert_eq!(Request::decode(&one(&r.encode().unwrap())).unwrap(), r);
        }
        let replies = [
            Reply::ProtocolVersion(true),
            Reply::ControllerVersion([5, 11, 2, 1234]),
            Reply::OutputRecipe {
                recipe: 1,
                types: vec!["DOUBLE".into(), "VECTOR6D".into()],
            },
            Reply::InputRecipe {
                recipe: 2,
                types: vec!["INT32".into()],
            },
            Reply::Start(true),
            Reply::Pause(false),
            Reply::Data {
                recipe: 1,
                values: vec![0; 56],
            },
            Reply::Text(text),
        ];
        for r in replies {
            assert_eq!(Reply::decode(&one(&r.encode().unwrap())).unwrap(), r);
        }
    }

    #[test]
    fn the_wire_layout_is_the_published_one() {
        // Request protocol version 2: size 5, 'V', 0x0002.
        assert_eq!(
            Request::ProtocolVersion(2).encode().unwrap(),
            [0, 5, b'V', 0, 2]
        );
        // Setup outputs: size, 'O', f64 BE frequency, names.
        let b = Request::SetupOutputs {
            frequency: 125.0,
            names: vec!["timestamp".into()],
        }
        .encode()
        .unwrap();
        assert_eq!(&b[..3], &[0, 20, b'O']);
        assert_eq!(&b[3..11], &125.0f64.to_be_bytes());
        assert_eq!(&b[11..], b"timestamp");
    }

    #[test]
    fn malformed_payloads_are_named_errors() {
        let p = |kind, payload: &[u8]| Package {
            kind,
            payload: payload.to_vec(),
        };
        assert!(matches!(
            Reply::decode(&p(b'v', &[0; 15])),
            Err(MessageError::BadLength { .. })
        ));
        assert!(matches!(
            Request::decode(&p(b'O', &f64::NAN.to_be_bytes())),
            Err(MessageError::BadFrequency { .. })
        ));
        assert!(matches!(
            Reply::decode(&p(b'Q', &[])),
            Err(MessageError::UnknownKind { kind: b'Q' })
        ));
        assert!(matches!(
            Reply::decode(&p(b'M', &[5, b'a'])),
            Err(MessageError::BadLength { .. })
        ));
        assert!(matches!(
            Reply::decode(&p(b'O', &[1, 0xff, 0xfe])),
            Err(MessageError::NotText { .. })
        ));
        // A text message that is not UTF-8 is still a message.
        match Reply::decode(&p(b'M', &[3, b'T', 0xe9, b't', 2, 0xff, b'x', 1])).unwrap() {
            Reply::Text(t) => {
                assert_eq!(t.message, "T\u{fffd}t");
                assert_eq!((t.source.as_str(), t.level), ("\u{fffd}x", 1));
            }
            r => panic!("{r:?}"),
        }
        // A trailing comma does not make an empty variable.
        let mut b = 500.0f64.to_be_bytes().to_vec();
        b.extend_from_slice(b"timestamp,actual_q,");
        match Request::decode(&p(b'O', &b)).unwrap() {
            Request::SetupOutputs { names, .. } => assert_eq!(names, ["timestamp", "actual_q"]),
            r => panic!("{r:?}"),
        }
    }
}
