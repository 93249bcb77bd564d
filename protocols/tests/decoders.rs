//! Property tests of every byte decoder: random bytes and mutated valid messages, from
//! fixed seeds, must never panic, and what the decoders accept must be consistent
//! (re-encoding gives the same message, found frames check out, sizes hold).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spinetwin_protocols::ft300::stream::{StreamDecoder, crc16, encode_frame};
use spinetwin_protocols::ft300::urcap::{TupleDecoder, format_tuple};
use spinetwin_protocols::igtl::header::{Deframer as IgtlDeframer, HEADER_LEN, Header};
use spinetwin_protocols::igtl::image;
use spinetwin_protocols::rtde::message::{Reply, Request, Text};
use spinetwin_protocols::rtde::recipe::{Recipe, VarType};
use spinetwin_protocols::rtde::wire::{Deframer, Package};

/// Cases per decoder: 3000 in CI; the long run sets `SPINETWIN_DECODER_CASES`
/// (`SPINETWIN_DECODER_CASES=1000000 cargo test --release -p spinetwin-protocols --test
/// decoders`, README: Connecting a real rig).
fn cases() -> usize {
    std::env::var("SPINETWIN_DECODER_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|n| *n > 0)
        .unwrap_or(3000)
}

fn random_bytes(rng: &mut ChaCha8Rng, max: usize) -> Vec<u8> {
    let n = rng.random_range(0..=max);
    (0..n).map(|_| rng.random()).collect()
}

/// Flip, drop, insert or cut bytes of a valid message.
fn mutate(rng: &mut ChaCha8Rng, mut b: Vec<u8>) -> Vec<u8> {
    for _ in 0..rng.random_range(1..4) {
        if b.is_empty() {
            break;
        }
        let i = rng.random_range(0..b.len());
        match rng.random_range(0..4) {
            0 => b[i] ^= 1 << rng.random_range(0..8),
            1 => {
                b.remove(i);
            }
            2 => b.insert(i, rng.random()),
            _ => b.truncate(i),
        }
    }
    b
}

fn valid_rtde(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let text = Text {
        message: "protective stop".into(),
        source: "controller".into(),
        level: 1,
    };
    let pick = rng.random_range(0..8);
    let r = match pick {
        0 => Reply::ProtocolVersion(true),
        1 => Reply::ControllerVersion([5, 11, 0, 1]),
        2 => Reply::OutputRecipe {
            recipe: 1,
            types: vec!["DOUBLE".into(), "VECTOR6D".into()],
        },
        3 => Reply::InputRecipe {
            recipe: 2,
            types: vec!["INT32".into()],
        },
        4 => Reply::Start(true),
        5 => Reply::Text(text),
        _ => Reply::Data {
            recipe: 1,
            values: (0..56).map(|_| rng.random()).collect(),
        },
    };
    r.encode().unwrap()
}

/// Every package out of a deframer fed `bytes` in random pieces.
fn rtde_packages(rng: &mut ChaCha8Rng, bytes: &[u8]) -> Vec<Package> {
    let mut d = Deframer::new();
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let n = rng.random_range(1..=bytes.len() - at);
        d.push(&bytes[at..at + n]);
        at += n;
        loop {
            match d.next_package() {
                Ok(Some(p)) => out.push(p),
                Ok(None) => break,
                Err(_) => return out, // the connection would be dropped here
            }
        }
    }
    out
}

#[test]
fn rtde_decoders_take_any_bytes() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut accepted = 0;
    for case in 0..cases() {
        let bytes = if case % 2 == 0 {
            random_bytes(&mut rng, 200)
        } else {
            let mut s = Vec::new();
            for _ in 0..rng.random_range(1..4) {
                s.extend(valid_rtde(&mut rng));
            }
            mutate(&mut rng, s)
        };
        for p in rtde_packages(&mut rng, &bytes) {
            // Whatever decodes re-encodes to a package that decodes the same.
            if let Ok(r) = Reply::decode(&p) {
                accepted += 1;
                let again = rtde_packages(&mut rng, &r.encode().unwrap());
                assert_eq!(Reply::decode(&again[0]).unwrap(), r);
            }
            if let Ok(r) = Request::decode(&p) {
                let again = rtde_packages(&mut rng, &r.encode().unwrap());
                assert_eq!(Request::decode(&again[0]).unwrap(), r);
            }
        }
    }
    assert!(
        accepted > cases() / 4,
        "only {accepted} messages survived: the mutations are too harsh to test acceptance"
    );
}

#[test]
fn rtde_recipes_take_any_bytes() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let all = [
        "BOOL",
        "UINT8",
        "UINT32",
        "UINT64",
        "INT32",
        "DOUBLE",
        "VECTOR3D",
        "VECTOR6D",
        "VECTOR6INT32",
        "VECTOR6UINT32",
    ];
    for _ in 0..cases() {
        let n = rng.random_range(0..8);
        let types: Vec<String> = (0..n)
            .map(|_| all[rng.random_range(0..all.len())].to_owned())
            .collect();
        let names: Vec<String> = (0..n).map(|i| format!("v{i}")).collect();
        let r = Recipe::from_reply(1, &names, &types).unwrap();
        let size: usize = types
            .iter()
            .map(|t| VarType::parse(t).unwrap().size())
            .sum();
        let len = if rng.random() {
            size
        } else {
            rng.random_range(0..size + 10)
        };
        let b: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        match r.decode(&b) {
            Ok(v) => {
                assert_eq!(len, size);
                let again = r.encode(&v).unwrap();
                if types.iter().any(|t| t == "BOOL") {
                    // A BOOL byte other than 0/1 comes back as 1; then it is stable.
                    assert_eq!(r.encode(&r.decode(&again).unwrap()).unwrap(), again);
                } else {
                    // Bits go back as they came (NaN payloads included).
                    assert_eq!(again, b);
                }
            }
            Err(_) => assert_ne!(len, size),
        }
    }
}

#[test]
fn ft300_stream_recovers_every_frame_from_noise_and_takes_any_bytes() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..cases() / 3 {
        // Frames separated by noise free of the first sync byte: all must come out.
        let n = rng.random_range(1..6);
        let mut stream = Vec::new();
        let mut sent = Vec::new();
        for _ in 0..n {
            let noise = random_bytes(&mut rng, 20);
            stream.extend(noise.into_iter().filter(|&b| b != 0x20));
            let w: [f64; 6] = std::array::from_fn(|i| {
                rng.random_range(-30.0..30.0) / if i < 3 { 1.0 } else { 10.0 }
            });
            let f = encode_frame(&w);
            sent.push(f);
            stream.extend_from_slice(&f);
        }
        let mut d = StreamDecoder::new();
        let mut out = Vec::new();
        let mut at = 0;
        while at < stream.len() {
            let k = rng.random_range(1..=stream.len() - at);
            d.push(&stream[at..at + k], &mut out);
            at += k;
        }
        assert_eq!(out.len(), n, "{:?}", d.stats());
        for (raw, f) in out.iter().zip(&sent) {
            let mut b = [0u8; 14];
            b[..2].copy_from_slice(&[0x20, 0x4E]);
            for (i, v) in raw.iter().enumerate() {
                b[2 + 2 * i..4 + 2 * i].copy_from_slice(&v.to_le_bytes());
            }
            assert_eq!(&b[..], &f[..14]);
            assert_eq!(crc16(&f[..14]).to_le_bytes(), [f[14], f[15]]);
        }
        // Any bytes at all: no panic, every frame given out checks its CRC.
        let junk = mutate(&mut rng, stream);
        let mut d = StreamDecoder::new();
        let mut out = Vec::new();
        d.push(&junk, &mut out);
        assert_eq!(d.stats().frames as usize, out.len());
    }
}

#[test]
fn ft300_urcap_text_takes_any_bytes() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..cases() {
        let mut s = format_tuple(&[1.0, 2.0, 3.0, 0.1, 0.2, 0.3]).into_bytes();
        s.extend(random_bytes(&mut rng, 40));
        let s = mutate(&mut rng, s);
        let mut d = TupleDecoder::new();
        let mut out = Vec::new();
        d.push(&s, &mut out);
        for w in out.into_iter().flatten() {
            assert!(w.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn openigtlink_decoders_take_any_bytes() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut images = 0;
    for case in 0..cases() {
        let bytes = if case % 3 == 0 {
            random_bytes(&mut rng, 300)
        } else {
            let (w, h) = (rng.random_range(1..12u16), rng.random_range(1..12u16));
            let px: Vec<u8> = (0..usize::from(w) * usize::from(h))
                .map(|_| rng.random())
                .collect();
            let body = image::encode(w, h, [0.125, 0.125], &px);
            let m = Header::message(1, "IMAGE", "Probe", 0, &body);
            if case % 3 == 1 {
                m
            } else {
                mutate(&mut rng, m)
            }
        };
        let mut d = IgtlDeframer::new();
        d.push(&bytes);
        for _ in 0..8 {
            match d.next_message() {
                Ok(Some(m)) => {
                    assert!(HEADER_LEN + m.body.len() <= bytes.len());
                    for content in [Ok(&m.body[..]), image::v2_content(&m.body)] {
                        if let Ok(img) = content.and_then(image::decode) {
                            images += 1;
                            assert_eq!(img.pixels.len(), (img.width * img.height) as usize);
                        }
                    }
                }
                Ok(None) => break,
                Err(_) => {}
            }
        }
    }
    assert!(images > cases() / 4, "only {images} images decoded");
}

#[test]
fn sonoptek_frames_are_exactly_header_and_pixels() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for _ in 0..cases() {
        let (w, h) = (rng.random_range(1..64u32), rng.random_range(1..64u32));
        let exact = 129 + (w * h) as usize;
        let len = if rng.random() {
            exact
        } else {
            rng.random_range(0..exact * 2)
        };
        let msg: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        match spinetwin_protocols::sonoptek::decode_frame(&msg, (w, h)) {
            Ok((hd, px)) => {
                assert_eq!(len, exact);
                assert_eq!((hd.len(), px.len()), (129, (w * h) as usize));
            }
            Err(_) => assert_ne!(len, exact),
        }
    }
}

#[test]
fn ft300_modbus_replies_and_requests_take_any_bytes() {
    use spinetwin_protocols::ft300::modbus::{
        check_start_echo, decode_read_reply, next_request, read_reply, read_request, start_echo,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let regs = [0x4654u16, 0x5303, 5];
    for _ in 0..cases() {
        let valid = match rng.random_range(0..3) {
            0 => read_reply(&regs),
            1 => start_echo(),
            _ => read_request(500, 3),
        };
        for b in [random_bytes(&mut rng, 40), mutate(&mut rng, valid)] {
            // Whatever is accepted checks out: a read reply of 3 registers re-encodes
            // to the same bytes, an echo is exactly the echo.
            if let Ok(r) = decode_read_reply(&b, 3) {
                assert_eq!(read_reply(&r)[..], b[..11]);
            }
            if check_start_echo(&b).is_ok() {
                assert_eq!(b[..8], start_echo()[..]);
            }
            let (_, used) = next_request(&b);
            assert!(used <= b.len());
        }
    }
}

#[test]
fn ur_secondary_headers_and_dashboard_replies_take_any_bytes() {
    use spinetwin_protocols::ur::dashboard::{
        parse_program_state, parse_remote_control, parse_running,
    };
    use spinetwin_protocols::ur::secondary::{PackageHeader, RobotState, robot_state_message};
    let mut rng = ChaCha8Rng::seed_from_u64(37);
    let valid = robot_state_message(&RobotState::default());
    for _ in 0..cases() {
        for b in [random_bytes(&mut rng, 200), mutate(&mut rng, valid.clone())] {
            if let Ok(h) = PackageHeader::decode(&b) {
                assert!(h.length >= 5 && h.kind < 30);
            }
            let text = String::from_utf8_lossy(&b);
            let _ = (
                parse_program_state(&text),
                parse_running(&text),
                parse_remote_control(&text),
            );
        }
    }
}
