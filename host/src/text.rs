//! People's text in and out: numbers and values as messages show them
//! (short, clipped, on one line), `MIN:MAX:N` ranges, files read with a
//! bound, and I/O errors as one-line reasons.

use std::fmt;
use std::path::Path;

/// A bad input: one line, naming what is wrong and what is allowed.
#[derive(Clone, Debug, PartialEq)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// A number as a message shows it: four significant digits, in exponent
/// form outside [1e-3, 1e6) (a damping ratio of 2.6e150, not 150 digits).
pub fn short_number(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    if !(1e-3..1e6).contains(&a) {
        return format!("{x:.3e}");
    }
    let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// A value as an error message shows it: cut after `SHOWN_MAX` characters.
pub fn clip(text: &str) -> String {
    let mut shown = one_line(&text.chars().take(SHOWN_MAX).collect::<String>());
    if text.chars().nth(SHOWN_MAX).is_some() {
        shown.push('…');
    }
    shown
}

/// User text as one line of a message: control characters (a newline in a
/// quoted TOML key, say) shown escaped.
pub fn one_line(text: &str) -> String {
    text.chars().flat_map(|c| if c.is_control() { c.escape_default().collect::<Vec<_>>() } else { vec![c] }).collect()
}

/// Longest value an error message repeats in full.
const SHOWN_MAX: usize = 40;

/// Most characters of a child's output a message quotes.
pub const SAID_MAX: usize = 300;

/// What a child process wrote (QEMU's stderr, sbatch's, a Python peer's)
/// as a message quotes it: its last `lines` non-empty lines joined with
/// " / ", control characters shown escaped and a run of one counted (a
/// flood of NUL bytes is `\u{0}×2048`, never raw bytes on the user's
/// terminal), the tail of at most [`SAID_MAX`] characters kept (a leading
/// `…` says the rest was cut).
pub fn said(bytes: &[u8], lines: usize) -> String {
    let text = String::from_utf8_lossy(bytes);
    let kept: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    let tail = kept[kept.len().saturating_sub(lines)..].join(" / ");
    // Pieces: a printable character, or a run of one control character.
    let mut pieces: Vec<String> = Vec::new();
    let mut chars = tail.chars().peekable();
    while let Some(c) = chars.next() {
        if !c.is_control() {
            pieces.push(c.to_string());
            continue;
        }
        let mut n = 1;
        while chars.next_if_eq(&c).is_some() {
            n += 1;
        }
        let shown: String = c.escape_default().collect();
        pieces.push(if n > 1 { format!("{shown}×{n}") } else { shown });
    }
    let mut room = SAID_MAX;
    let mut from = pieces.len();
    while from > 0 && pieces[from - 1].chars().count() <= room {
        from -= 1;
        room -= pieces[from].chars().count();
    }
    let mut quoted = if from > 0 { String::from("…") } else { String::new() };
    quoted.extend(pieces.drain(from..));
    quoted
}

/// `MIN:MAX:N` → N evenly spaced values.
pub fn parse_range(text: &str) -> Result<Vec<f64>, InputError> {
    let bad =
        |why: &str| InputError(format!("{}: {why}; expected MIN:MAX:N, e.g. -20:60:401", clip(&format!("{text:?}"))));
    let parts: Vec<&str> = text.split(':').collect();
    if parts.len() != 3 {
        return Err(bad("three fields needed"));
    }
    let min: f64 = parts[0].trim().parse().map_err(|_| bad("MIN is not a number"))?;
    let max: f64 = parts[1].trim().parse().map_err(|_| bad("MAX is not a number"))?;
    let n: usize = parts[2].trim().parse().map_err(|_| bad("N is not a whole number"))?;
    if !(min.is_finite() && max.is_finite()) || min.abs() > 1e4 || max.abs() > 1e4 {
        return Err(bad("MIN and MAX must be finite, within ±1e4 rad/s"));
    }
    if max < min {
        return Err(bad("MAX must be >= MIN"));
    }
    if !(1..=1_000_000).contains(&n) || (n == 1 && max != min) {
        return Err(bad("N must be in [2, 1000000] (or 1 with MIN = MAX)"));
    }
    Ok((0..n).map(|i| if n == 1 { min } else { min + (max - min) * i as f64 / (n - 1) as f64 }).collect())
}

/// Bytes a scenario or campaign file may have: far above any real one (the
/// built-in scenario written out is 3 kB), so that a source that never ends
/// (`--scenario /dev/zero`, a pipe from `yes`) is refused, not read forever.
pub const FILE_MAX: u64 = 1 << 20;

/// Reads a scenario or campaign file of at most [`FILE_MAX`] bytes of UTF-8.
pub fn read_bounded(path: &Path) -> Result<String, InputError> {
    use std::io::Read;
    let what = |why: String| InputError(format!("cannot read {}: {why}", path.display()));
    let file = std::fs::File::open(path).map_err(|e| what(io_reason(&e)))?;
    let mut bytes = Vec::new();
    file.take(FILE_MAX + 1).read_to_end(&mut bytes).map_err(|e| what(io_reason(&e)))?;
    if bytes.len() as u64 > FILE_MAX {
        return Err(what(format!("more than {} KiB (a scenario file is a few kB of TOML)", FILE_MAX >> 10)));
    }
    String::from_utf8(bytes).map_err(|_| what("not UTF-8 text".into()))
}

/// The reason of an I/O error without the "(os error N)" tail.
pub fn io_reason(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.find(" (os error") {
        Some(i) => s[..i].to_lowercase(),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_childs_output_is_quoted_printable_and_clipped() {
        // A QEMU flooding its stderr with NUL bytes and escapes.
        let mut flood = b"qemu: starting\n".to_vec();
        flood.extend(std::iter::repeat_n(0u8, 5000));
        flood.extend_from_slice(b"\x1b[2J\x07 the end\r\n");
        let s = said(&flood, 3);
        assert!(s.chars().all(|c| !c.is_control()), "{s:?}");
        assert!(s.chars().count() <= SAID_MAX + 1, "{} characters", s.chars().count());
        assert_eq!(s, "qemu: starting / \\u{0}×5000\\u{1b}[2J\\u{7} the end");
        let long = "x".repeat(1000);
        let s = said(long.as_bytes(), 3);
        assert!(s.starts_with('…') && s.chars().count() == SAID_MAX + 1, "{s}");
        assert_eq!(said(b"a\n\nb\nc\nd\n", 3), "b / c / d");
        assert_eq!(said(b"", 3), "");
    }
}
