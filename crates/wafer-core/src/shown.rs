//! Numbers in messages as people write them: a value computed from others, such as
//! `rho^2 + rho (1 + h1) = 100.24`, is shown to 12 significant digits in its shortest form,
//! not with the binary rounding of the sum (`100.24000000000001`); very small and very large
//! magnitudes in exponent form (`1e-11`, not `0.00000000001`). A value a user gave is echoed
//! as it is ([`Exact`]), only the form chosen the same way.

use core::fmt;

/// `x` shown to 12 significant digits: rounded there, then in the shortest form that reads
/// back to the rounded value; exponent form below 1e-4 and from 1e15 on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shown(pub f64);

impl fmt::Display for Shown {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        if !x.is_finite() || x == 0.0 {
            return write!(f, "{x}");
        }
        let mut buf = Buf { bytes: [0; 32], len: 0 };
        let rounded = match fmt::write(&mut buf, format_args!("{x:.11e}")) {
            Ok(()) => core::str::from_utf8(&buf.bytes[..buf.len]).ok().and_then(|s| s.parse::<f64>().ok()),
            Err(_) => None,
        }
        .unwrap_or(x);
        if (1e-4..1e15).contains(&rounded.abs()) {
            write!(f, "{rounded}")
        } else {
            write!(f, "{rounded:e}")
        }
    }
}

/// `x` itself, in the shortest form that reads back to it, exponent form below 1e-4 and from
/// 1e15 on: a value a user gave, echoed in a message (`-1e-9`, not `-0.000000001`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exact(pub f64);

impl fmt::Display for Exact {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        if !x.is_finite() || x == 0.0 || (1e-4..1e15).contains(&x.abs()) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:e}")
        }
    }
}

/// A stack buffer for the rounding (no allocation: the crate is `no_std`).
struct Buf {
    bytes: [u8; 32],
    len: usize,
}

impl fmt::Write for Buf {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len + s.len();
        if end > self.bytes.len() {
            return Err(fmt::Error);
        }
        self.bytes[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{Exact, Shown};
    use alloc::format;

    #[test]
    fn numbers_are_shown_as_written() {
        let h2 = 0.2f64 * 0.2 + 0.2 * (1.0 + 500.0);
        assert_eq!(format!("{h2}"), "100.24000000000001");
        assert_eq!(format!("{}", Shown(h2)), "100.24");
        for (x, text) in [
            (0.1 + 0.2, "0.3"),
            (30.0, "30"),
            (-2.5e-3, "-0.0025"),
            (1e-11, "1e-11"),
            (1.5e-13, "1.5e-13"),
            (6.02214076e23, "6.02214076e23"),
            (1.0 / 3.0, "0.333333333333"),
            (0.0, "0"),
            (f64::INFINITY, "inf"),
            (f64::NAN, "NaN"),
        ] {
            assert_eq!(format!("{}", Shown(x)), text, "{x:e}");
        }
        assert_eq!(format!("{}", Exact(0.1 + 0.2)), "0.30000000000000004");
        assert_eq!(format!("{}", Exact(-1e-9)), "-1e-9");
        assert_eq!(format!("{}", Exact(1.0000000000000002)), "1.0000000000000002");
    }
}
