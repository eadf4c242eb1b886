//! How exploration's arrays grow, and what a growth costs the budget.
//!
//! Arrays double up to a mebibyte, then jump to a capacity the allocator
//! maps on its own, so that they grow by moving page tables instead of
//! being copied. [`vec_growth`] tells the memory budget
//! ([`super::budget`]) what a growth will ask for before it is made.

use super::budget::Growth;

/// Bytes past which a growing array jumps to [`MAPPED_BYTES`].
pub(super) const SMALL_BYTES: usize = 1 << 20;

/// A capacity the allocator serves with its own memory mapping, and then
/// grows by moving page tables (glibc's `realloc` uses `mremap` for
/// mappings, and maps every request of 32 MiB or more), never by copying.
/// Below it, glibc raises its threshold for mapping to the size of the
/// biggest block freed, the old state tables among them, and a growing
/// edge array is then copied at every doubling. The capacity is address
/// space until written: no page of it is backed before then.
pub(super) const MAPPED_BYTES: usize = 32 << 20;

/// Makes room for `extra` more items in `v`.
#[inline(always)]
pub(super) fn make_room<T>(v: &mut Vec<T>, extra: usize) {
    if v.capacity() - v.len() < extra {
        grow(v, extra);
    }
}

#[cold]
pub(super) fn grow<T>(v: &mut Vec<T>, extra: usize) {
    let want = grown_len(v.len(), v.capacity(), extra, std::mem::size_of::<T>());
    v.reserve_exact(want - v.len());
}

/// The capacity [`make_room`] gives an array of `len` items of `size`
/// bytes and capacity `cap` that needs room for `extra` more.
pub(super) fn grown_len(len: usize, cap: usize, extra: usize, size: usize) -> usize {
    let size = size.max(1);
    let mut want = (len + extra).max(cap * 2);
    if want * size > SMALL_BYTES {
        want = want.max(MAPPED_BYTES / size);
    }
    want
}

/// How [`make_room`] for `extra` more items would change the bytes `v`
/// holds. An array smaller than [`MAPPED_BYTES`] is copied as it grows.
pub(super) fn vec_growth<T>(v: &Vec<T>, extra: usize) -> Growth {
    let size = std::mem::size_of::<T>();
    let old = v.capacity() * size;
    let new = if v.capacity() - v.len() >= extra {
        old
    } else {
        grown_len(v.len(), v.capacity(), extra, size) * size
    };
    Growth {
        old,
        new,
        copied: new != old && old < MAPPED_BYTES,
    }
}

/// True when `v` has room for `extra` more items without growing.
#[inline(always)]
pub(super) fn has_room<T>(v: &Vec<T>, extra: usize) -> bool {
    v.capacity() - v.len() >= extra
}
