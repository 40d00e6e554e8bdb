//! [`Shared`]: an array that the lanes of the parallel engine write at once, each only its
//! own elements. Uses nothing of the engine.
//!
//! The serial engine owns its arrays outright and uses them like a `Vec`. The parallel
//! engine (`crate::engine::parallel`) gives each lane an alias of the same arrays
//! ([`Shared::alias`]); its rule guarantees that no element is written by one lane while
//! another reads or writes it, so every access goes through a reference to one element,
//! never to the whole array. The arrays never grow or shrink while aliased.

use std::ops::{Index, IndexMut};
use std::ptr::NonNull;

/// A fixed-length array, owned (it frees its memory) or an alias of an owned one.
pub struct Shared<T> {
    ptr: NonNull<T>,
    len: usize,
    /// The allocation's capacity, for an owned array; `None` for an alias.
    capacity: Option<usize>,
}

// An owned `Shared<T>` is a `Vec<T>`; an alias is handed to another thread only under the
// parallel engine's rule (see the module doc).
unsafe impl<T: Send> Send for Shared<T> {}
unsafe impl<T: Sync> Sync for Shared<T> {}

impl<T> Shared<T> {
    /// Takes over `v`'s memory (allocated as it was: huge pages stay huge pages).
    pub fn new(v: Vec<T>) -> Self {
        let mut v = std::mem::ManuallyDrop::new(v);
        Shared {
            // A Vec's pointer is never null.
            ptr: NonNull::new(v.as_mut_ptr()).unwrap_or(NonNull::dangling()),
            len: v.len(),
            capacity: Some(v.capacity()),
        }
    }

    /// Another handle on the same elements, which does not free them.
    ///
    /// # Safety
    /// The alias must not outlive `self`, and no element may be written through one handle
    /// while it is read or written through another at the same time.
    pub unsafe fn alias(&self) -> Self {
        Shared {
            ptr: self.ptr,
            len: self.len,
            capacity: None,
        }
    }

    /// Number of elements.
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// All the elements (for whole-state reads, made when no lane is running).
    #[inline]
    pub fn as_slice(&self) -> &[T] {
        // SAFETY: ptr and len describe a live allocation of initialised elements.
        unsafe { std::slice::from_raw_parts(self.ptr.as_ptr(), self.len) }
    }

    /// Element `i`, if there is one.
    #[inline]
    pub fn get(&self, i: usize) -> Option<&T> {
        // SAFETY: in bounds; see the module doc for concurrent use.
        (i < self.len).then(|| unsafe { &*self.ptr.as_ptr().add(i) })
    }
}

impl<T> Index<usize> for Shared<T> {
    type Output = T;
    #[inline]
    fn index(&self, i: usize) -> &T {
        assert!(i < self.len, "index {i} out of {}", self.len);
        // SAFETY: in bounds; see the module doc for concurrent use.
        unsafe { &*self.ptr.as_ptr().add(i) }
    }
}

impl<T> IndexMut<usize> for Shared<T> {
    #[inline]
    fn index_mut(&mut self, i: usize) -> &mut T {
        assert!(i < self.len, "index {i} out of {}", self.len);
        // SAFETY: in bounds; one element only, see the module doc for concurrent use.
        unsafe { &mut *self.ptr.as_ptr().add(i) }
    }
}

impl<T> Drop for Shared<T> {
    fn drop(&mut self) {
        if let Some(capacity) = self.capacity {
            // SAFETY: an owned array is the Vec it was made from.
            drop(unsafe { Vec::from_raw_parts(self.ptr.as_ptr(), self.len, capacity) });
        }
    }
}

impl<T: Clone> Clone for Shared<T> {
    /// A copy of the elements, owned (also when cloning an alias).
    fn clone(&self) -> Self {
        Shared::new(crate::engine::memory::collected(
            self.len,
            self.as_slice().iter().cloned(),
        ))
    }
}

impl<T> std::fmt::Debug for Shared<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Shared({} elements{})",
            self.len,
            if self.capacity.is_some() {
                ""
            } else {
                ", alias"
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_alias_sees_and_makes_the_owners_changes_and_frees_nothing() {
        let mut owned = Shared::new(vec![1u64, 2, 3]);
        let mut alias = unsafe { owned.alias() };
        alias[1] = 20;
        owned[2] = 30;
        assert_eq!(alias.as_slice(), &[1, 20, 30]);
        drop(alias);
        assert_eq!(owned.as_slice(), &[1, 20, 30]);
        let copy = owned.clone();
        owned[0] = 0;
        assert_eq!(copy.as_slice(), &[1, 20, 30]);
        assert_eq!(owned.get(3), None);
    }
}
