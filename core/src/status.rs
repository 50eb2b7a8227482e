//! Per-pose status flags (a bit set that crosses the wire as an integer).

use std::fmt;

/// Per-pose result flags. `Status::OK` (no bit set) means the result is valid and within
/// every limit. Names follow `cli-contract.md`.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Status(pub u32);

impl Status {
    /// No flag raised.
    pub const OK: Status = Status(0);
    /// A component is NaN or infinite, or the quaternion's norm is off by more than 1e-6.
    pub const INVALID_INPUT: Status = Status(1 << 0);
    /// A prismatic length is outside `[l_min, l_max]`.
    pub const OUT_OF_STROKE: Status = Status(1 << 1);
    /// A rotary input is outside `[φ_min, φ_max]`.
    pub const ANGLE_OUT_OF_RANGE: Status = Status(1 << 2);
    /// The orientation cannot be reached by some limb (`|C| > r`, model.md §4).
    pub const UNREACHABLE: Status = Status(1 << 3);
    /// A limb axis is parallel to its U-joint axis (`|a_i × u_i| = 0`).
    pub const U_JOINT_SINGULAR: Status = Status(1 << 4);
    /// `det J_dir = 0` (position direct singularity).
    pub const POSITION_SINGULAR: Status = Status(1 << 5);
    /// `det D = 0` (orientation direct, type II).
    pub const ORIENTATION_SINGULAR: Status = Status(1 << 6);
    /// Some `b_i = -v_i·(u_i × w_i) = 0` (inverse, type I).
    pub const INVERSE_SINGULAR: Status = Status(1 << 7);
    /// The inputs admit no assembly (a limb of length ≤ 0, a negative radicand, or no real
    /// orientation).
    pub const NO_ASSEMBLY: Status = Status(1 << 8);
    /// Tracking FK did not converge from the hint; in all-solution FK, a mode whose root
    /// could not be certified (returned, not dropped: model.md §5, step 6).
    pub const NOT_CONVERGED: Status = Status(1 << 9);
    /// Joint-angle or link-distance interference (model.md §7).
    pub const INTERFERENCE: Status = Status(1 << 10);

    /// Every flag with its contract name, in bit order.
    pub const NAMES: [(Status, &'static str); 11] = [
        (Status::INVALID_INPUT, "invalid_input"),
        (Status::OUT_OF_STROKE, "out_of_stroke"),
        (Status::ANGLE_OUT_OF_RANGE, "angle_out_of_range"),
        (Status::UNREACHABLE, "unreachable"),
        (Status::U_JOINT_SINGULAR, "u_joint_singular"),
        (Status::POSITION_SINGULAR, "position_singular"),
        (Status::ORIENTATION_SINGULAR, "orientation_singular"),
        (Status::INVERSE_SINGULAR, "inverse_singular"),
        (Status::NO_ASSEMBLY, "no_assembly"),
        (Status::NOT_CONVERGED, "not_converged"),
        (Status::INTERFERENCE, "interference"),
    ];

    /// All defined bits.
    pub const ALL: Status = Status((1 << 11) - 1);

    /// True when no flag is raised.
    pub fn is_ok(self) -> bool {
        self.0 == 0
    }

    /// True when every flag of `other` is raised in `self`.
    pub fn contains(self, other: Status) -> bool {
        self.0 & other.0 == other.0
    }

    /// True when any flag of `other` is raised in `self`.
    pub fn intersects(self, other: Status) -> bool {
        self.0 & other.0 != 0
    }

    /// Raises `other`'s flags when `cond` holds (branch-free).
    #[inline(always)]
    pub fn set_if(&mut self, cond: bool, other: Status) {
        self.0 |= other.0 * cond as u32;
    }

    /// Parses `ok` or `name|name|…` (the CSV form).
    pub fn parse(s: &str) -> Option<Status> {
        let s = s.trim();
        if s == "ok" || s.is_empty() {
            return Some(Status::OK);
        }
        let mut out = Status::OK;
        for part in s.split('|') {
            let (flag, _) = Status::NAMES.iter().find(|(_, n)| *n == part.trim())?;
            out |= *flag;
        }
        Some(out)
    }
}

impl std::ops::BitOr for Status {
    type Output = Status;
    fn bitor(self, rhs: Status) -> Status {
        Status(self.0 | rhs.0)
    }
}

impl std::ops::BitOrAssign for Status {
    fn bitor_assign(&mut self, rhs: Status) {
        self.0 |= rhs.0;
    }
}

impl fmt::Display for Status {
    /// `ok`, or the raised flags' names joined by `|` (cli-contract.md).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_ok() {
            return f.write_str("ok");
        }
        let mut first = true;
        for (flag, name) in Status::NAMES {
            if self.contains(flag) {
                if !first {
                    f.write_str("|")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        if self.0 & !Status::ALL.0 != 0 {
            write!(f, "{}unknown_0x{:x}", if first { "" } else { "|" }, self.0 & !Status::ALL.0)?;
        }
        Ok(())
    }
}

impl fmt::Debug for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Status({self})")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_round_trips_through_its_csv_form() {
        let s = Status::OUT_OF_STROKE | Status::UNREACHABLE | Status::INTERFERENCE;
        assert_eq!(s.to_string(), "out_of_stroke|unreachable|interference");
        assert_eq!(Status::parse(&s.to_string()), Some(s));
        assert_eq!(Status::OK.to_string(), "ok");
        assert_eq!(Status::parse("ok"), Some(Status::OK));
        assert_eq!(Status::parse("bogus"), None);
    }
}
