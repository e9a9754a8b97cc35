//! The rings the partition bound counts in ([`Ring`]): integers modulo `2^128`
//! ([`Wrap128`]) and modulo a Mersenne prime ([`Mersenne`]); the count is exact when
//! its residues modulo all three are known and their moduli's product exceeds it.

/// The arithmetic of a count: integers modulo `2^128` or modulo a Mersenne prime
/// (the moduli beyond `2^128`: a quick reduction), values held in `u128`.
pub(super) trait Ring {
    fn mul(a: u128, z: u64) -> u128;
    fn neg(a: u128) -> u128;
    fn add(a: u128, b: u128) -> u128;
}

/// Modulo `2^128`: wrapping arithmetic.
pub(super) struct Wrap128;

impl Ring for Wrap128 {
    #[inline]
    fn mul(a: u128, z: u64) -> u128 {
        a.wrapping_mul(z as u128)
    }
    #[inline]
    fn neg(a: u128) -> u128 {
        a.wrapping_neg()
    }
    #[inline]
    fn add(a: u128, b: u128) -> u128 {
        a.wrapping_add(b)
    }
}

/// Modulo the Mersenne prime `2^B - 1` (`B` = 61 or 31), values below it.
pub(super) struct Mersenne<const B: u32>;

impl<const B: u32> Mersenne<B> {
    const P: u128 = (1 << B) - 1;

    /// `x mod P` for `x < 2^122`: folded twice.
    #[inline]
    fn reduce(x: u128) -> u128 {
        let y = (x & Self::P) + (x >> B);
        let y = (y & Self::P) + (y >> B);
        if y >= Self::P { y - Self::P } else { y }
    }
}

impl<const B: u32> Ring for Mersenne<B> {
    #[inline]
    fn mul(a: u128, z: u64) -> u128 {
        Self::reduce(a * Self::reduce(z as u128))
    }
    #[inline]
    fn neg(a: u128) -> u128 {
        if a == 0 { 0 } else { Self::P - a }
    }
    #[inline]
    fn add(a: u128, b: u128) -> u128 {
        let s = a + b;
        if s >= Self::P { s - Self::P } else { s }
    }
}
