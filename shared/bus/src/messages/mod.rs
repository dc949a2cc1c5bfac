//! Messages of every service, `#[repr(C)]` and `ZeroCopySend` so they live in shared memory.
//!
//! Rules shared by all of them:
//! - every message carries a sequence number and CLOCK_MONOTONIC nanosecond stamps;
//! - enumerations travel as `u32` codes, decoded with `TryFrom` by the reader: a value written by
//!   a faulty or newer peer becomes an error, never undefined behaviour;
//! - sizes that vary use [`crate::fixed`] containers of fixed capacity.

pub mod arm;
pub mod cable;
pub mod frame;
pub mod perception;

pub use arm::*;
pub use cable::*;
pub use frame::*;
pub use perception::*;

use iceoryx2::prelude::*;

/// A point in image pixels (x right, y down), as the paper's keypoints are given.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PixelPoint {
    pub x: f32,
    pub y: f32,
}

impl PixelPoint {
    pub const fn new(x: f32, y: f32) -> Self {
        Self { x, y }
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }

    pub fn distance(&self, other: &PixelPoint) -> f32 {
        ((self.x - other.x).powi(2) + (self.y - other.y).powi(2)).sqrt()
    }
}

/// A code that did not name any variant of the enumeration it was read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnknownCode {
    pub field: &'static str,
    pub code: u32,
}

impl std::fmt::Display for UnknownCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "unknown {} code {}", self.field, self.code)
    }
}

impl std::error::Error for UnknownCode {}

/// Declares a `#[repr(u32)]` enumeration with its wire conversion (`as u32` / `TryFrom<u32>`).
macro_rules! wire_enum {
    ($(#[$meta:meta])* $name:ident, $field:literal { $($(#[$vmeta:meta])* $variant:ident = $code:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $code),+
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            pub const fn code(self) -> u32 {
                self as u32
            }
        }

        impl TryFrom<u32> for $name {
            type Error = $crate::messages::UnknownCode;

            fn try_from(code: u32) -> Result<Self, Self::Error> {
                match code {
                    $($code => Ok($name::$variant),)+
                    _ => Err($crate::messages::UnknownCode { field: $field, code }),
                }
            }
        }
    };
}
pub(crate) use wire_enum;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_round_trips_and_unknown_codes_fail() {
        for kind in PrimitiveKind::ALL {
            assert_eq!(PrimitiveKind::try_from(kind.code()), Ok(*kind));
        }
        for kind in FaultKind::ALL {
            assert_eq!(FaultKind::try_from(kind.code()), Ok(*kind));
        }
        for kind in RejectionKind::ALL {
            assert_eq!(RejectionKind::try_from(kind.code()), Ok(*kind));
        }
        for fmt in PixelFormat::ALL {
            assert_eq!(PixelFormat::try_from(fmt.code()), Ok(*fmt));
        }
        let err = PrimitiveKind::try_from(999).unwrap_err();
        assert_eq!(err.field, "primitive");
        assert_eq!(err.to_string(), "unknown primitive code 999");
    }
}
