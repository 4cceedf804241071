//! Small AVX2 helpers shared by the vector forms of the pair filters (the slab real space's
//! pair-list filter and batch compaction, the contact list's touching test): AVX2 has no
//! compress, so the lanes kept by a 4-bit mask are moved to the front by a shuffle looked up
//! from the mask, and the whole vector is stored (the caller leaves room for the overhang).

#![cfg(all(target_arch = "x86_64", target_feature = "avx2"))]

use std::arch::x86_64::*;

/// Byte shuffles (`pshufb`) that move the 32-bit lanes set in a 4-bit mask to the front.
const PACK32: [[u8; 16]; 16] = {
    let mut t = [[0x80u8; 16]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut lane, mut to) = (0, 0);
        while lane < 4 {
            if (mask >> lane) & 1 == 1 {
                let mut b = 0;
                while b < 4 {
                    t[mask][4 * to + b] = (4 * lane + b) as u8;
                    b += 1;
                }
                to += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    t
};

/// `vpermd` indices that move the 64-bit lanes set in a 4-bit mask to the front.
const PACK64: [[i32; 8]; 16] = {
    let mut t = [[0i32; 8]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut lane, mut to) = (0, 0);
        while lane < 4 {
            if (mask >> lane) & 1 == 1 {
                t[mask][2 * to] = 2 * lane as i32;
                t[mask][2 * to + 1] = 2 * lane as i32 + 1;
                to += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    t
};

/// The 32-bit lanes of `v` set in the 4-bit mask `keep`, moved to the front (the rest zero).
///
/// # Safety
/// `keep` < 16.
#[inline(always)]
pub(crate) unsafe fn pack32(v: __m128i, keep: usize) -> __m128i {
    _mm_shuffle_epi8(v, _mm_loadu_si128(PACK32.get_unchecked(keep).as_ptr() as *const __m128i))
}

/// The 64-bit lanes of `v` set in the 4-bit mask `keep`, moved to the front (the rest
/// copies of lane 0).
///
/// # Safety
/// `keep` < 16.
#[inline(always)]
pub(crate) unsafe fn pack64(v: __m256d, keep: usize) -> __m256d {
    let p = _mm256_loadu_si256(PACK64.get_unchecked(keep).as_ptr() as *const __m256i);
    _mm256_castsi256_pd(_mm256_permutevar8x32_epi32(_mm256_castpd_si256(v), p))
}
