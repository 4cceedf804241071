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
                t[mask][2 * to] = 2 * lane;
                t[mask][2 * to + 1] = 2 * lane + 1;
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

/// |x_i − x_j + s|² [m²] of the four listed pairs `k` (particle indices `first`/`second`,
/// image codes `image` into the shift table `images`, positions `pos` (n, 3) [m]), with the
/// scalar operations in their order: each separation is one vector, (x_i − x_j) + s, with a
/// zero fourth lane (masked loads: x_j may be the last row of `pos`), and the squares are
/// summed as (x² + y²) + (z² + 0) by `vhaddpd`, which is (x² + y²) + z² bit for bit.
///
/// # Safety
/// Every k indexes `first`, `second` and `image`, and their particle indices index `pos`.
#[inline(always)]
pub(crate) unsafe fn separation2_of_four(k: [usize; 4], first: &[u32], second: &[u32], image: &[u8], images: &[[f64; 3]; crate::neighbor::verlet_list::IMAGE_CODES], pos: &[[f64; 3]]) -> __m256d {
    let xyz = _mm256_set_epi64x(0, -1, -1, -1);
    let (pos, table) = (pos.as_ptr() as *const f64, images.as_ptr() as *const f64);
    let row = |base: *const f64, r: usize| _mm256_maskload_pd(base.add(3 * r), xyz);
    let sq = k.map(|k| {
        let (i, j) = (*first.get_unchecked(k) as usize, *second.get_unchecked(k) as usize);
        let s = row(table, crate::neighbor::verlet_list::image_index(*image.get_unchecked(k)));
        let d = _mm256_add_pd(_mm256_sub_pd(row(pos, i), row(pos, j)), s);
        _mm256_mul_pd(d, d)
    });
    let (h01, h23) = (_mm256_hadd_pd(sq[0], sq[1]), _mm256_hadd_pd(sq[2], sq[3]));
    _mm256_add_pd(_mm256_permute2f128_pd::<0x20>(h01, h23), _mm256_permute2f128_pd::<0x31>(h01, h23))
}
