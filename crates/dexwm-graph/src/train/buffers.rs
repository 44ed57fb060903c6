//! Large buffers kept between training calls. One step's activations of a
//! batch are hundreds of megabytes; fresh allocations that size are mapped
//! from the OS and zeroed page by page on every call, and unmapped with a TLB
//! flush on every core after it, which cost more than the arithmetic. Buffers
//! return to a per-type pool when dropped and the next call reuses them.

use super::Real;
use std::sync::Mutex;

/// Buffers smaller than this many values are left to the allocator.
const MIN_POOLED: usize = 1 << 16;
/// At most this many bytes are kept in each pool.
const MAX_POOLED_BYTES: usize = 4 << 30;

/// The free buffers of one scalar type.
#[derive(Debug)]
pub struct Pool<T> {
    free: Mutex<Vec<Vec<T>>>,
}

impl<T> Pool<T> {
    /// An empty pool.
    pub const fn new() -> Self {
        Self { free: Mutex::new(Vec::new()) }
    }

    /// The smallest kept buffer that holds `len` values, if any.
    fn take(&self, len: usize) -> Option<Vec<T>> {
        if len < MIN_POOLED {
            return None;
        }
        let mut free = self.free.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let best = free.iter().enumerate().filter(|(_, v)| v.capacity() >= len).min_by_key(|(_, v)| v.capacity());
        let i = best.map(|(i, _)| i)?;
        Some(free.swap_remove(i))
    }

    fn put(&self, v: Vec<T>) {
        if v.capacity() < MIN_POOLED {
            return;
        }
        let mut free = self.free.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        free.push(v);
        let bytes = |free: &[Vec<T>]| free.iter().map(|v| v.capacity() * size_of::<T>()).sum::<usize>();
        while bytes(&free) > MAX_POOLED_BYTES {
            let smallest = free.iter().enumerate().min_by_key(|(_, v)| v.capacity()).map(|(i, _)| i);
            match smallest {
                Some(i) => drop(free.swap_remove(i)),
                None => break,
            }
        }
    }

    /// Frees every kept buffer.
    pub fn clear(&self) {
        self.free.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clear();
    }
}

impl<T> Default for Pool<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// A vector whose storage goes back to its type's pool when dropped.
#[derive(Debug)]
pub(crate) struct Buf<T: Real>(Vec<T>);

impl<T: Real> Buf<T> {
    /// `len` zeros.
    pub(crate) fn zeroed(len: usize) -> Self {
        let mut b = Self::any(len);
        b.0.fill(T::ZERO);
        b
    }

    /// `len` values left from an earlier use (or zeros): for outputs written whole.
    pub(crate) fn any(len: usize) -> Self {
        let mut v = T::pool().take(len).unwrap_or_else(|| Vec::with_capacity(len));
        v.truncate(len);
        v.resize(len, T::ZERO);
        Self(v)
    }

    /// A copy of `values`.
    pub(crate) fn copy_of(values: &[T]) -> Self {
        let mut b = Self::any(values.len());
        b.0.copy_from_slice(values);
        b
    }

    /// The values, leaving the storage to the caller.
    pub(crate) fn into_vec(mut self) -> Vec<T> {
        std::mem::take(&mut self.0)
    }
}

impl<T: Real> Drop for Buf<T> {
    fn drop(&mut self) {
        T::pool().put(std::mem::take(&mut self.0));
    }
}

impl<T: Real> std::ops::Deref for Buf<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.0
    }
}

impl<T: Real> std::ops::DerefMut for Buf<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.0
    }
}
