//! Disjoint writes from several workers into one slice.
//!
//! The threaded passes that keep the serial bits (P3M assignment and interpolation, the
//! Coulomb term's force sum) write elements that no other worker writes — a permutation of
//! the charges, or the mesh rows a worker owns — but not in contiguous ranges, so the slice
//! cannot be split safely. [`SharedMut`] hands out those elements by index; each caller
//! states, where it indexes, why no two workers reach the same one.

use std::marker::PhantomData;

/// A slice that several workers write at disjoint indices.
pub struct SharedMut<'a, T> {
    ptr: *mut T,
    len: usize,
    _slice: PhantomData<&'a mut [T]>,
}

// SAFETY: the wrapper only hands out `&mut T` through the unsafe `get`, whose callers
// guarantee that no two threads hold the same element; `T: Send` lets elements be written
// from another thread.
unsafe impl<T: Send> Send for SharedMut<'_, T> {}
unsafe impl<T: Send> Sync for SharedMut<'_, T> {}

impl<'a, T> SharedMut<'a, T> {
    /// Borrows `slice` mutably for the lifetime of the wrapper.
    pub fn new(slice: &'a mut [T]) -> Self {
        SharedMut { ptr: slice.as_mut_ptr(), len: slice.len(), _slice: PhantomData }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the slice is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The first element (for raw writes whose callers keep to disjoint indices).
    pub fn as_ptr(&self) -> *mut T {
        self.ptr
    }

    /// The element at `i` (bounds-checked).
    ///
    /// # Safety
    /// No other reference to element `i` exists while the returned one is alive (in
    /// particular, no other worker gets the same `i`).
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn get(&self, i: usize) -> &mut T {
        assert!(i < self.len, "index {i} out of {}", self.len);
        &mut *self.ptr.add(i)
    }

    /// The elements `range` (bounds-checked).
    ///
    /// # Safety
    /// As for [`SharedMut::get`], for every index of the range.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn range(&self, range: std::ops::Range<usize>) -> &mut [T] {
        assert!(range.start <= range.end && range.end <= self.len, "range {range:?} out of {}", self.len);
        std::slice::from_raw_parts_mut(self.ptr.add(range.start), range.end - range.start)
    }
}

/// Runs `f(offset, chunk)` over `data` in chunks of `chunk` elements on `pool`, or once on the
/// whole of it without one: for per-element passes, whose result does not depend on the split.
pub fn for_chunks_mut<T: Send>(pool: Option<&rayon::ThreadPool>, data: &mut [T], chunk: usize, f: impl Fn(usize, &mut [T]) + Sync) {
    use rayon::prelude::*;
    match pool {
        Some(pool) => pool.install(|| data.par_chunks_mut(chunk).enumerate().for_each(|(c, part)| f(c * chunk, part))),
        None => f(0, data),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    /// Workers writing a permutation of the indices each reach every element once.
    #[test]
    fn disjoint_writes_through_a_permutation() {
        let n = 10_000;
        let perm: Vec<usize> = (0..n).map(|k| (k * 7919) % n).collect();
        let mut out = vec![0usize; n];
        let shared = SharedMut::new(&mut out);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        pool.install(|| {
            perm.par_chunks(97).enumerate().for_each(|(c, ks)| {
                for (o, &i) in ks.iter().enumerate() {
                    // SAFETY: `perm` is a permutation (7919 is prime to n), so each i once.
                    *unsafe { shared.get(i) } = c * 97 + o;
                }
            })
        });
        for (k, &i) in perm.iter().enumerate() {
            assert_eq!(out[i], k);
        }
    }
}
