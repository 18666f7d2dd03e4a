//! Counter-based random streams: a generator keyed by (seed, domain, counters), so rows of a
//! frame rendered in parallel, or moves of an axis, get the same numbers whatever the order.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// Stream domains, so equal counters in different uses draw unrelated numbers.
pub(crate) const DOMAIN_FRAME_NOISE: u64 = 1;
pub(crate) const DOMAIN_HOT_PIXELS: u64 = 2;
pub(crate) const DOMAIN_PLACEMENT: u64 = 3;
pub(crate) const DOMAIN_OPERATOR: u64 = 4;
pub(crate) const DOMAIN_HANDS: u64 = 5;

/// SplitMix64's finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator for one (seed, domain, a, b) key.
pub(crate) fn stream(seed: u64, domain: u64, a: u64, b: u64) -> Pcg64Mcg {
    let k1 = mix(seed ^ mix(domain));
    let k2 = mix(k1 ^ mix(a.wrapping_add(0x5851_F42D_4C95_7F2D)));
    let k3 = mix(k2 ^ mix(b.wrapping_add(0x1405_7B7E_F767_814F)));
    let low = mix(k3 ^ 0xA076_1D64_78BD_642F);
    let mut bytes = [0u8; 16];
    bytes[..8].copy_from_slice(&low.to_le_bytes());
    bytes[8..].copy_from_slice(&k3.to_le_bytes());
    Pcg64Mcg::from_seed(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn same_key_same_numbers_other_key_other_numbers() {
        let draw = |a, b| stream(7, DOMAIN_FRAME_NOISE, a, b).random::<u64>();
        assert_eq!(draw(3, 4), draw(3, 4));
        assert_ne!(draw(3, 4), draw(4, 3));
        assert_ne!(draw(3, 4), draw(3, 5));
        assert_ne!(
            stream(7, DOMAIN_FRAME_NOISE, 1, 1).random::<u64>(),
            stream(7, DOMAIN_PLACEMENT, 1, 1).random::<u64>()
        );
    }
}
