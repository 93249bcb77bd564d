//! The script interface as UR's documents describe it, not as our driver writes: the
//! rules a program text must keep to be taken, the structure check of spinetwin's
//! program (the emulator does not run URScript, so it checks what it would otherwise
//! trust), and the 79-byte rule for the socket the program came on.

use spinetwin_protocols::ur::program;

/// Why a program text was not run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Discarded {
    /// It breaks the script interface's rules (`def`/`sec` in column 1, indented body,
    /// `end` last).
    Rules(String),
    /// The client closed the socket before reading the controller's first state
    /// package (at least 79 bytes).
    Unread,
    /// The robot is in Local Control: programs from the network are refused.
    LocalControl,
    /// spinetwin's program, but not a valid URScript program (blocks, functions).
    Structure(String),
}

impl std::fmt::Display for Discarded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Rules(w) => write!(f, "breaks the script interface's rules: {w}"),
            Self::Unread => write!(
                f,
                "the socket closed before {} bytes were read from it",
                spinetwin_protocols::ur::secondary::MIN_READ_BYTES
            ),
            Self::LocalControl => write!(f, "the robot is in Local Control"),
            Self::Structure(w) => write!(f, "not a valid program: {w}"),
        }
    }
}

/// Whether UR's script interface takes `text` as a program, by the rules of UR's script
/// manual (not by what our driver sends): the first line starts in column 1 with `def `
/// or `sec `, every line after it but the last is indented (blank and comment lines
/// aside), and the
/// last line is `end`. A text that breaks them is discarded, and whatever program was
/// running keeps running.
pub fn script_interface_accepts(text: &str) -> Result<(), String> {
    let lines: Vec<&str> = text.trim_end_matches(['\n', '\r']).lines().collect();
    let (Some(first), Some(last)) = (lines.first(), lines.last()) else {
        return Err("an empty script".into());
    };
    if !(first.starts_with("def ") || first.starts_with("sec ")) {
        return Err(format!(
            "the first line does not start with `def` or `sec`: {first:?}"
        ));
    }
    if last.trim_end() != "end" || lines.len() < 2 {
        return Err(format!("the last line is not `end`: {last:?}"));
    }
    for (i, l) in lines[1..lines.len() - 1].iter().enumerate() {
        // Blank lines and comments aside: the interpreter skips them.
        if !l.trim().is_empty() && !l.starts_with([' ', '\t', '#']) {
            return Err(format!("line {} is not indented: {l:?}", i + 2));
        }
    }
    Ok(())
}

/// Whether `text` is a complete program as the script interface reads a stream: a
/// `def`/`sec` line in column 1 and, as the last line, `end` in column 1.
pub fn is_complete(text: &str) -> bool {
    let t = text.trim_end_matches(['\n', '\r', ' ', '\t']);
    (t.starts_with("def ") || t.starts_with("sec ")) && t.lines().last() == Some("end")
}

/// URScript functions spinetwin's program may call (UR's script manual); anything else
/// would fail on a controller.
const URSCRIPT_FUNCTIONS: &[&str] = &[
    "set_tcp",
    "rtde_set_watchdog",
    "speedl",
    "stopl",
    "sync",
    "sleep",
    "read_input_integer_register",
    "read_input_float_register",
    "write_output_integer_register",
    "write_output_float_register",
    "textmsg",
    "p",
];

/// Keywords that take parentheses without being calls.
const KEYWORDS: &[&str] = &["while", "if", "elif", "and", "or", "not", "return"];

/// Check spinetwin's program as a controller would compile it: blocks balance (`def`,
/// `sec`, `thread`, `while`, `if` and `for` open one, `end` closes one; `elif` and
/// `else` do not), every call is a URScript function or one the program defines, and
/// the idle branch yields robot time (`sync()` after `stopl`), without which the loop
/// spins and the controller reports "Lost communication with Controller".
pub fn check_structure(text: &str) -> Result<(), String> {
    let mut depth = 0i32;
    let mut defined: Vec<String> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let l = line.split('#').next().unwrap_or("").trim();
        let first = l.split([' ', '(', ':']).next().unwrap_or("");
        match first {
            "def" | "sec" | "thread" => {
                let name = l[first.len()..].trim().split('(').next().unwrap_or("");
                defined.push(name.trim().to_owned());
                depth += 1;
            }
            "while" | "if" | "for" => depth += 1,
            "end" => {
                depth -= 1;
                if depth < 0 {
                    return Err(format!("line {}: `end` without a block", n + 1));
                }
            }
            _ => {}
        }
    }
    if depth != 0 {
        return Err(format!("{depth} block(s) not closed by `end`"));
    }
    for (n, line) in text.lines().enumerate() {
        let l = line.split('#').next().unwrap_or("");
        // Every identifier directly followed by `(` is a call.
        let bytes = l.as_bytes();
        let mut i = 0;
        while i < bytes.len() {
            if bytes[i].is_ascii_alphabetic() || bytes[i] == b'_' {
                let start = i;
                while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                    i += 1;
                }
                let word = &l[start..i];
                let quoted = l[..start].matches('"').count() % 2 == 1;
                if !quoted
                    && bytes.get(i) == Some(&b'(')
                    && !KEYWORDS.contains(&word)
                    && !URSCRIPT_FUNCTIONS.contains(&word)
                    && !defined.iter().any(|d| d == word)
                {
                    return Err(format!(
                        "line {}: `{word}` is not a URScript function",
                        n + 1
                    ));
                }
            } else {
                i += 1;
            }
        }
    }
    let idle_yields = text
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("stopl("))
        .nth(1)
        .is_some_and(|l| l.trim() == "sync()");
    if text.contains("stopl(") && !idle_yields {
        return Err("the `stopl` branch does not consume robot time (no `sync()` after it)".into());
    }
    Ok(())
}

/// The handshake spinetwin's program plays: the token it writes once.
pub fn handshake_of(text: &str) -> Option<i32> {
    program::token_of(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_interface_takes_one_def_end_program_and_discards_the_rest() {
        let ours = program::script(0.002, 10.0, [0.0, 0.0, 0.315, 0.0, 0.0, 0.0], 5);
        assert_eq!(script_interface_accepts(&ours), Ok(()));
        // What the driver once sent: the program, then a call after `end`.
        let old = format!("{ours}spinetwin_control()\n");
        let e = script_interface_accepts(&old).unwrap_err();
        assert!(e.contains("last line is not `end`"), "{e}");
        for (bad, says) in [
            ("  def f():\n  x = 1\nend\n", "first line"),
            ("def f():\nx = 1\nend\n", "line 2 is not indented"),
            ("def f():\n  x = 1\n", "last line"),
            ("", "empty"),
        ] {
            let e = script_interface_accepts(bad).unwrap_err();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
        assert_eq!(
            script_interface_accepts("sec s():\n  x = 1\n\n# a comment\n  y = 2\nend"),
            Ok(())
        );
    }

    #[test]
    fn a_program_is_complete_at_its_last_end() {
        let ours = program::script(0.008, 10.0, [0.0; 6], 5);
        assert!(is_complete(&ours));
        assert!(!is_complete(&ours[..ours.len() - 5]));
        assert!(!is_complete(&format!("{ours}spinetwin_control()\n")));
        assert!(!is_complete("  def f():\nend\n"));
    }

    #[test]
    fn our_program_is_a_valid_program_and_broken_ones_are_not() {
        let ours = program::script(0.008, 10.0, [0.0, 0.0, 0.315, 0.0, 0.0, 0.0], 5);
        assert_eq!(check_structure(&ours), Ok(()));
        assert_eq!(handshake_of(&ours), Some(5));
        // The old idle branch: `stopl` alone spins the loop without yielding.
        let spinning = ours.replace("      sync()\n", "");
        let e = check_structure(&spinning).unwrap_err();
        assert!(e.contains("sync()"), "{e}");
        // An unbalanced block, an unknown function.
        let e = check_structure(&ours.replacen("    end\n", "", 1)).unwrap_err();
        assert!(e.contains("not closed"), "{e}");
        let e = check_structure(&ours.replace("speedl(", "speedz(")).unwrap_err();
        assert!(e.contains("`speedz` is not a URScript function"), "{e}");
        // Text in quotes is not a call.
        assert_eq!(
            check_structure("def f():\n  textmsg(\"no(t a call\")\nend\n"),
            Ok(())
        );
    }
}
