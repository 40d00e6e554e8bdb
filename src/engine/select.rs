//! Selections that stay conditional moves.
//!
//! `if c { a } else { b }` on a `c` that is data (is this pair earlier? is this velocity
//! positive?) costs a pipeline flush each time a branch predictor guesses it wrong, about
//! one time in two for such data. The compiler makes a selection of two `f64` a branch
//! whatever way it is written (plainly, on the bits, or with
//! `std::hint::select_unpredictable`: the x86-64 instruction set has no conditional move
//! between floating-point registers), so on x86-64 [`select`] moves the bits through a
//! `cmov` the compiler cannot see through. Elsewhere it is the plain selection.

/// `if c { a } else { b }`, without a branch on x86-64.
#[inline(always)]
pub fn select(c: bool, a: f64, b: f64) -> f64 {
    f64::from_bits(select_bits(c, a.to_bits(), b.to_bits()))
}

/// [`select`] of the 64 bits themselves.
#[inline(always)]
pub fn select_bits(c: bool, a: u64, b: u64) -> u64 {
    #[cfg(target_arch = "x86_64")]
    {
        let mut r = b;
        // SAFETY: register operations only (a test and a conditional move); no memory,
        // no stack, flags only clobbered.
        unsafe {
            std::arch::asm!(
                "test {c}, {c}",
                "cmovnz {r}, {a}",
                c = in(reg_byte) c as u8,
                a = in(reg) a,
                r = inout(reg) r,
                options(pure, nomem, nostack),
            );
        }
        r
    }
    #[cfg(not(target_arch = "x86_64"))]
    if c {
        a
    } else {
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selects_either_value_to_the_bit() {
        for (a, b) in [
            (1.5, -2.0),
            (-0.0, 0.0),
            (f64::INFINITY, f64::NAN),
            (0.0, 0.0),
        ] {
            assert_eq!(select(true, a, b).to_bits(), f64::to_bits(a));
            assert_eq!(select(false, a, b).to_bits(), f64::to_bits(b));
        }
        assert_eq!(select_bits(true, u64::MAX, 3), u64::MAX);
        assert_eq!(select_bits(false, u64::MAX, 3), 3);
    }
}
