//! The crates' layering (ARCHITECTURE.md): which workspace crates each may depend on,
//! and which heavy or device-facing libraries it must not compile. Read from
//! `cargo tree` (normal dependencies, the host platform), so a forbidden edge anywhere
//! in a crate's dependency tree fails here, direct or not.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeSet;
use std::process::Command;

/// A crate and what its tree may and may not hold.
struct Rule {
    krate: &'static str,
    /// The workspace crates allowed in its tree.
    workspace: &'static [&'static str],
    /// Libraries that must not be in its tree.
    forbidden: &'static [&'static str],
}

const WORKSPACE: &[&str] = &[
    "spinetwin",
    "spinetwin-core",
    "spinetwin-protocols",
    "spinetwin-sim",
    "spinetwin-emulate",
    "spinetwin-hw",
    "spinetwin-localizer-onnx",
    "spinetwin-recording",
];

/// Sockets, serial ports, WebSockets.
const DEVICE_IO: &[&str] = &["serialport", "tungstenite"];

const RULES: &[Rule] = &[
    Rule {
        krate: "spinetwin-core",
        workspace: &[],
        forbidden: &[
            "tract-onnx",
            "mcap",
            "rapier3d",
            "serialport",
            "tungstenite",
            "rerun",
        ],
    },
    Rule {
        krate: "spinetwin-protocols",
        workspace: &[],
        forbidden: &[
            "tract-onnx",
            "mcap",
            "rapier3d",
            "serialport",
            "tungstenite",
            "nalgebra",
        ],
    },
    Rule {
        krate: "spinetwin-localizer-onnx",
        workspace: &["spinetwin-core"],
        forbidden: &["mcap", "rapier3d", "serialport", "tungstenite"],
    },
    Rule {
        krate: "spinetwin-recording",
        workspace: &["spinetwin-core"],
        forbidden: &["tract-onnx", "rapier3d", "serialport", "tungstenite"],
    },
    Rule {
        krate: "spinetwin-sim",
        workspace: &["spinetwin-core"],
        forbidden: &["tract-onnx", "mcap", "serialport", "tungstenite", "rerun"],
    },
    Rule {
        krate: "spinetwin-emulate",
        workspace: &["spinetwin-core", "spinetwin-sim", "spinetwin-protocols"],
        forbidden: &["tract-onnx", "mcap", "rerun"],
    },
    Rule {
        krate: "spinetwin-hw",
        workspace: &["spinetwin-core", "spinetwin-protocols"],
        forbidden: &["tract-onnx", "mcap", "rapier3d", "parry3d", "rerun"],
    },
];

/// The package names in `krate`'s normal-dependency tree (itself excluded).
fn tree(krate: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "tree", "--locked", "-e", "normal", "--prefix", "none", "-f", "{p}", "-p", krate,
        ])
        .output()
        .expect("running cargo tree");
    assert!(
        out.status.success(),
        "cargo tree -p {krate}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let names = parse_tree(&String::from_utf8_lossy(&out.stdout));
    names.into_iter().filter(|n| n != krate).collect()
}

/// Package names from `cargo tree --prefix none -f {p}` lines ("name vX.Y.Z (...)").
fn parse_tree(text: &str) -> BTreeSet<String> {
    text.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_owned)
        .collect()
}

/// Every violation of `rule` in a tree.
fn violations(rule: &Rule, names: &BTreeSet<String>) -> Vec<String> {
    let mut v = Vec::new();
    for n in names {
        if WORKSPACE.contains(&n.as_str()) && !rule.workspace.contains(&n.as_str()) {
            v.push(format!("{} must not depend on {n}", rule.krate));
        }
        if rule.forbidden.contains(&n.as_str()) {
            v.push(format!("{} must not compile {n}", rule.krate));
        }
    }
    v
}

#[test]
fn every_crate_keeps_to_its_layer() {
    let mut all = Vec::new();
    for rule in RULES {
        all.extend(violations(rule, &tree(rule.krate)));
    }
    assert!(
        all.is_empty(),
        "layering broken (ARCHITECTURE.md):\n{}",
        all.join("\n")
    );
}

#[test]
fn every_workspace_crate_has_a_rule_and_the_binary_sits_on_top() {
    for w in WORKSPACE.iter().filter(|w| **w != "spinetwin") {
        assert!(
            RULES.iter().any(|r| r.krate == *w),
            "no layering rule for {w}"
        );
    }
    let top = tree("spinetwin");
    for w in WORKSPACE.iter().filter(|w| **w != "spinetwin") {
        assert!(top.contains(*w), "the binary does not use {w}");
    }
}

#[test]
fn a_forbidden_edge_is_caught() {
    // What `cargo tree -p spinetwin-hw` would print if hw pulled in the ONNX localizer.
    let text = "spinetwin-hw v0.1.0 (/x/hw)\nspinetwin-core v0.1.0 (/x/core)\n\
                spinetwin-localizer-onnx v0.1.0 (/x/localizer-onnx)\ntract-onnx v0.22.0\n";
    let hw = RULES.iter().find(|r| r.krate == "spinetwin-hw").unwrap();
    let names: BTreeSet<String> = parse_tree(text)
        .into_iter()
        .filter(|n| n != "spinetwin-hw")
        .collect();
    let v = violations(hw, &names);
    assert_eq!(
        v,
        vec![
            "spinetwin-hw must not depend on spinetwin-localizer-onnx".to_owned(),
            "spinetwin-hw must not compile tract-onnx".to_owned(),
        ]
    );
}

#[test]
fn the_protocols_open_no_socket_and_no_port() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("protocols/src");
    let mut stack = vec![dir];
    let mut files = 0;
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                files += 1;
                let text = std::fs::read_to_string(&p).unwrap();
                for bad in [
                    "std::net",
                    "TcpStream",
                    "UdpSocket",
                    "std::fs",
                    "std::thread",
                ]
                .iter()
                .chain(DEVICE_IO)
                {
                    assert!(!text.contains(bad), "{} uses {bad}", p.display());
                }
            }
        }
    }
    assert!(files >= 10, "found only {files} protocol sources");
}

#[test]
fn the_hal_uses_no_other_module_of_the_core() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("core/src/hal");
    let mut files = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let text = std::fs::read_to_string(&p).unwrap();
        files += 1;
        // Code only: a doc comment may link to the loop that uses the traits.
        for (i, line) in text.lines().enumerate() {
            if line.trim_start().starts_with("//") {
                continue;
            }
            if let Some(at) = line.find("crate::") {
                let rest = &line[at + "crate::".len()..];
                assert!(
                    rest.starts_with("hal"),
                    "{}:{}: the HAL reaches into the core: {line}",
                    p.display(),
                    i + 1
                );
            }
        }
    }
    assert!(files >= 8, "found only {files} HAL sources");
}
