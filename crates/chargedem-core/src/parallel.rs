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

/// Appends `part(run)` of every run in `runs` to `out`, in order: the vector that
/// `extend_from_slice` run after run gives. With `pool`, each worker copies a contiguous group
/// of runs into its place (its offset the lengths of the runs before the group), so that
/// joining the runs that the workers of a threaded pass found is not a serial copy (at 10⁵
/// grains, the pair arrays of a rebuild are ~30 MB).
pub fn append_runs<R: Sync, T: Copy + Send + Sync>(pool: Option<&rayon::ThreadPool>, runs: &[R], part: impl Fn(&R) -> &[T] + Sync, out: &mut Vec<T>) {
    use rayon::prelude::*;
    let total: usize = runs.iter().map(|r| part(r).len()).sum();
    out.reserve(total);
    let workers = pool.map_or(1, |p| p.current_num_threads()).min(runs.len());
    let (Some(pool), true) = (pool, workers > 1) else {
        for r in runs {
            out.extend_from_slice(part(r));
        }
        return;
    };
    let old = out.len();
    let spare = SharedMut::new(&mut out.spare_capacity_mut()[..total]);
    pool.install(|| {
        (0..workers).into_par_iter().for_each(|t| {
            let group = runs.len() * t / workers..runs.len() * (t + 1) / workers;
            let mut at: usize = runs[..group.start].iter().map(|r| part(r).len()).sum();
            for r in &runs[group] {
                let src = part(r);
                // SAFETY: the runs' places [at, at + len) tile [0, total), each written once.
                unsafe { write_at(&spare, at, src) };
                at += src.len();
            }
        })
    });
    // SAFETY: the `total` values after the old length were all written above.
    unsafe { out.set_len(old + total) };
}

/// Sets `out` to a copy of `src`, in chunks on `pool` if given.
pub fn copy_on<T: Copy + Send + Sync>(pool: Option<&rayon::ThreadPool>, src: &[T], out: &mut Vec<T>) {
    out.clear();
    match pool {
        Some(pool) if src.len() > COPY_CHUNK => {
            use rayon::prelude::*;
            out.reserve(src.len());
            let spare = SharedMut::new(&mut out.spare_capacity_mut()[..src.len()]);
            // SAFETY: chunk c's place starts at c COPY_CHUNK; the chunks tile the copy.
            pool.install(|| src.par_chunks(COPY_CHUNK).enumerate().for_each(|(c, part)| unsafe { write_at(&spare, c * COPY_CHUNK, part) }));
            // SAFETY: every value of `src.len()` was written above.
            unsafe { out.set_len(src.len()) };
        }
        _ => out.extend_from_slice(src),
    }
}

/// Copies `src` into `dst[at..at + src.len()]` (uninitialised room of a vector).
///
/// # Safety
/// No one else touches those values during the call.
unsafe fn write_at<T: Copy>(dst: &SharedMut<std::mem::MaybeUninit<T>>, at: usize, src: &[T]) {
    let place = dst.range(at..at + src.len());
    std::ptr::copy_nonoverlapping(src.as_ptr(), place.as_mut_ptr().cast::<T>(), src.len());
}

/// Values per task of [`copy_on`].
const COPY_CHUNK: usize = 1 << 15;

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

    /// Joining runs and copying on a pool give the vectors of the serial extend, appended to
    /// what was there, including empty runs.
    #[test]
    fn append_runs_and_copy_on_match_the_serial_extend() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
        let runs: Vec<Vec<u64>> = (0..37).map(|r| (0..(r * 7919) % 3000).map(|k| (r * 100_000 + k) as u64).collect()).collect();
        let mut serial = vec![7u64, 8];
        for r in &runs {
            serial.extend_from_slice(r);
        }
        for p in [None, Some(&pool)] {
            let mut out = vec![7u64, 8];
            append_runs(p, &runs, |r| &r[..], &mut out);
            assert_eq!(out, serial);
            let mut copy = vec![1u64; 5];
            copy_on(p, &serial, &mut copy);
            assert_eq!(copy, serial);
        }
        assert!(serial.len() > COPY_CHUNK, "the copy takes more than one chunk");
    }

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
