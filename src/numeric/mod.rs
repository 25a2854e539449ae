//! Numerics shared by the hierarchy, the tasks and the solver, and depending on none of them: a
//! leaf module, so that `task` (manipulability's determinant) and `hierarchy` (a level's own
//! damping) need not import the solver they feed.

pub mod dls;
pub mod nearest;

use std::fmt;

/// A number as a person writes it, for reports such as `setik check`: six significant digits,
/// no trailing zeros (0.05 + 0.8203047484373349 prints 0.870305, −1.7127999999999999 prints
/// −1.7128, 0.005 prints 0.005), `inf` and `NaN` as Rust writes them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Human(pub f64);

impl fmt::Display for Human {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        if !x.is_finite() || x == 0.0 {
            return write!(f, "{}", if x == 0.0 { 0.0 } else { x });
        }
        // Decimals for six significant digits, at most 12 (below that, scientific notation).
        let magnitude = x.abs().log10().floor() as i32;
        if magnitude < -6 {
            return write!(f, "{x:.5e}");
        }
        let decimals = (5 - magnitude).clamp(0, 12) as usize;
        let s = format!("{x:.decimals$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.')
        } else {
            &s
        };
        // "-0" after rounding a tiny negative is 0.
        f.write_str(if s == "-0" { "0" } else { s })
    }
}

#[cfg(test)]
mod tests {
    use super::Human;

    #[test]
    fn numbers_print_as_a_person_writes_them() {
        let cases = [
            (0.05 + 0.8203047484373349, "0.870305"),
            (-1.7127999999999999, "-1.7128"),
            (0.005, "0.005"),
            (0.0005, "0.0005"),
            (5.462880558742252, "5.46288"),
            (2.0, "2"),
            (-0.01, "-0.01"),
            (1234567.0, "1234567"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
            (0.0, "0"),
            (-0.0, "0"),
            (3e-9, "3.00000e-9"),
        ];
        for (x, want) in cases {
            assert_eq!(Human(x).to_string(), want, "{x:?}");
        }
    }
}
