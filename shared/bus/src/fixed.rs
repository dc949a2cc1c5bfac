//! Fixed-capacity containers with a defined (`#[repr(C)]`) layout for shared-memory messages.
//!
//! `heapless::Vec` and `heapless::String` are what the processes build and edit, but their
//! layout is not `#[repr(C)]`, so they cannot cross a process boundary. These wire forms hold a
//! length and an inline array, convert from and to the heapless types, and treat the length as
//! untrusted: a reader never indexes past the capacity, whatever another process wrote.

use iceoryx2::prelude::*;

/// A fixed-capacity vector with a C layout: `len` items used out of `N`.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
pub struct FixedVec<T: Copy + ZeroCopySend, const N: usize> {
    len: u32,
    items: [T; N],
}

impl<T: Copy + ZeroCopySend + Default, const N: usize> Default for FixedVec<T, N> {
    fn default() -> Self {
        Self {
            len: 0,
            items: [T::default(); N],
        }
    }
}

impl<T: Copy + ZeroCopySend + PartialEq, const N: usize> PartialEq for FixedVec<T, N> {
    /// Equal when the used items are equal; what lies beyond `len` does not count.
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

/// The container is full; the item that did not fit is returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CapacityExceeded;

impl std::fmt::Display for CapacityExceeded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "fixed capacity exceeded")
    }
}

impl std::error::Error for CapacityExceeded {}

impl<T: Copy + ZeroCopySend + Default, const N: usize> FixedVec<T, N> {
    pub const CAPACITY: usize = N;

    pub fn new() -> Self {
        Self::default()
    }

    pub fn push(&mut self, item: T) -> Result<(), CapacityExceeded> {
        let len = self.len();
        if len >= N {
            return Err(CapacityExceeded);
        }
        self.items[len] = item;
        self.len = (len + 1) as u32;
        Ok(())
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Copies a slice in; fails without change if it does not fit.
    pub fn from_slice(items: &[T]) -> Result<Self, CapacityExceeded> {
        if items.len() > N {
            return Err(CapacityExceeded);
        }
        let mut out = Self::default();
        out.items[..items.len()].copy_from_slice(items);
        out.len = items.len() as u32;
        Ok(out)
    }

    pub fn from_heapless(items: &heapless::Vec<T, N>) -> Self {
        // A heapless::Vec<T, N> never holds more than N items, so this cannot fail.
        let mut out = Self::default();
        out.items[..items.len()].copy_from_slice(items);
        out.len = items.len() as u32;
        out
    }

    pub fn to_heapless(&self) -> heapless::Vec<T, N> {
        heapless::Vec::from_slice(self.as_slice()).unwrap_or_default()
    }
}

impl<T: Copy + ZeroCopySend, const N: usize> FixedVec<T, N> {
    /// The used length, clamped to the capacity: a corrupt length from another process can make
    /// the content wrong, never the access out of bounds.
    pub fn len(&self) -> usize {
        (self.len as usize).min(N)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True when the stored length is larger than the capacity (a corrupt message).
    pub fn length_is_corrupt(&self) -> bool {
        self.len as usize > N
    }

    pub fn as_slice(&self) -> &[T] {
        &self.items[..self.len()]
    }

    pub fn iter(&self) -> std::slice::Iter<'_, T> {
        self.as_slice().iter()
    }

    pub fn as_mut_slice(&mut self) -> &mut [T] {
        let len = self.len();
        &mut self.items[..len]
    }
}

/// A fixed-capacity UTF-8 string with a C layout, for fault reasons and error messages.
#[derive(Clone, Copy, ZeroCopySend)]
#[repr(C)]
pub struct FixedStr<const N: usize> {
    len: u32,
    bytes: [u8; N],
}

impl<const N: usize> Default for FixedStr<N> {
    fn default() -> Self {
        Self {
            len: 0,
            bytes: [0; N],
        }
    }
}

impl<const N: usize> FixedStr<N> {
    /// Copies `text`, cut at a character boundary if it is longer than the capacity: a message
    /// that explains a fault must never fail to be built because the explanation is long.
    pub fn truncated(text: &str) -> Self {
        let mut end = text.len().min(N);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut out = Self::default();
        out.bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        out.len = end as u32;
        out
    }

    pub fn from_heapless(text: &heapless::String<N>) -> Self {
        Self::truncated(text.as_str())
    }

    /// The text; invalid UTF-8 written by a faulty peer is shown as far as it is valid.
    pub fn as_str(&self) -> &str {
        let bytes = &self.bytes[..(self.len as usize).min(N)];
        match std::str::from_utf8(bytes) {
            Ok(s) => s,
            Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.as_str().is_empty()
    }
}

impl<const N: usize> std::fmt::Debug for FixedStr<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl<const N: usize> PartialEq for FixedStr<N> {
    fn eq(&self, other: &Self) -> bool {
        self.as_str() == other.as_str()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_until_full_then_refuse() {
        let mut v = FixedVec::<u32, 3>::new();
        for i in 0..3 {
            v.push(i).unwrap();
        }
        assert_eq!(v.push(9), Err(CapacityExceeded));
        assert_eq!(v.as_slice(), &[0, 1, 2]);
    }

    #[test]
    fn heapless_round_trip() {
        let mut h = heapless::Vec::<i16, 4>::new();
        h.push(-3).unwrap();
        h.push(7).unwrap();
        let wire = FixedVec::from_heapless(&h);
        assert_eq!(wire.to_heapless(), h);
        assert_eq!(
            FixedVec::<i16, 1>::from_slice(&[1, 2]).err(),
            Some(CapacityExceeded)
        );
    }

    #[test]
    fn corrupt_length_is_clamped_not_trusted() {
        let mut v = FixedVec::<u8, 2>::from_slice(&[1, 2]).unwrap();
        v.len = 1_000;
        assert!(v.length_is_corrupt());
        assert_eq!(v.as_slice(), &[1, 2]);
    }

    #[test]
    fn fixed_str_truncates_on_char_boundary() {
        let s = FixedStr::<5>::truncated("ab\u{00e9}\u{00e9}z");
        assert_eq!(s.as_str(), "ab\u{00e9}");
        let mut bad = FixedStr::<4>::truncated("abcd");
        bad.bytes[2] = 0xff;
        assert_eq!(bad.as_str(), "ab");
    }
}
