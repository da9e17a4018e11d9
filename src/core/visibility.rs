//! Primitive classes and the shadow-ray visibility table of the light-depth method.
//!
//! Every mesh is synthetic (inserted CG), support (modelled real surface that must receive
//! shadows and reflections) or environment (the rest of the real place, looked up in the map).
//! A fourth class, captured, is no file's: it is the surface the map's own depths describe where
//! no modelled mesh lies (`method::depth_surface`), real things nobody modelled.
//! Shadow rays ask [`blocks`] whether a hit on a given class occludes a light seen from a
//! point of a given class; closest-hit rays see every class. Both ray engines implement
//! occlusion through this one table so they cannot drift apart.

use std::fmt;
use std::str::FromStr;

/// What a primitive stands for in the augmented scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u32)]
pub enum PrimClass {
    /// Inserted CG objects: ordinary materials, ordinary transport.
    Synthetic = 0,
    /// Modelled real surfaces that receive shadows and reflections of synthetic objects.
    Support = 1,
    /// The rest of the modelled real place: never shaded, its colour comes from the map.
    Environment = 2,
    /// The real place the map's depths describe where no mesh is modelled (built by the
    /// renderer, never named in a scene file): never shaded, its colour is its own map pixel's.
    Captured = 3,
}

impl PrimClass {
    /// All classes, in `repr` order.
    pub const ALL: [PrimClass; 4] =
        [PrimClass::Synthetic, PrimClass::Support, PrimClass::Environment, PrimClass::Captured];

    /// The classes a scene file may give a mesh.
    pub const IN_FILES: [PrimClass; 3] = [PrimClass::Synthetic, PrimClass::Support, PrimClass::Environment];

    /// Is this the real place whose colour the map gives wherever it is seen (environment or
    /// captured)?
    #[inline]
    pub const fn is_backdrop(self) -> bool {
        matches!(self, PrimClass::Environment | PrimClass::Captured)
    }

    /// Lower-case name as written in scene files.
    pub fn name(self) -> &'static str {
        match self {
            PrimClass::Synthetic => "synthetic",
            PrimClass::Support => "support",
            PrimClass::Environment => "environment",
            PrimClass::Captured => "captured",
        }
    }

    /// The class's bit in a class set (`1 << self as u32`): geometry masks, the lanes of the
    /// BVH's triangle blocks, [`blocking_mask`] and `accel::class_bits` all use it.
    #[inline]
    pub const fn bit(self) -> u32 {
        1 << self as u32
    }

    /// Inverse of `self as u32`; `None` for values that name no class.
    pub fn from_u32(v: u32) -> Option<PrimClass> {
        PrimClass::ALL.get(v as usize).copied()
    }
}

impl fmt::Display for PrimClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A class name that is not one of the three.
#[derive(Debug, thiserror::Error)]
#[error("unknown primitive class '{0}': expected one of synthetic, support, environment")]
pub struct UnknownClass(pub String);

impl FromStr for PrimClass {
    type Err = UnknownClass;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PrimClass::IN_FILES.into_iter().find(|c| c.name() == s).ok_or_else(|| UnknownClass(s.to_string()))
    }
}

/// Does a hit on a primitive of class `hit` block a shadow ray leaving a point of class `origin`?
///
/// | origin \ hit | synthetic | support | environment | captured |
/// |---|---|---|---|---|
/// | synthetic | blocked | blocked | passes | blocked |
/// | support   | blocked | passes  | passes | passes |
///
/// Environment primitives never block (the lights lie on them). Support–support occlusion is
/// already in the photograph, and so is the occlusion of support points by captured ones. A
/// captured surface is a real object standing in the room (a cabinet nobody modelled): it hides
/// the map's lights behind it from a synthetic object beside it, as it does in reality, while the
/// lights on its own surface are reached (shadow rays stop short of them). Shadow rays never
/// leave environment or captured points (they are not shaded); for completeness such a ray is
/// treated like a support one.
#[inline]
pub fn blocks(origin: PrimClass, hit: PrimClass) -> bool {
    match (origin, hit) {
        (_, PrimClass::Environment) => false,
        (_, PrimClass::Synthetic) => true,
        (PrimClass::Synthetic, PrimClass::Support | PrimClass::Captured) => true,
        (_, PrimClass::Support | PrimClass::Captured) => false,
    }
}

/// Bit mask of the hit classes that block a shadow ray from `origin` (bit `c as u32` set when
/// class `c` blocks). Lets a backend implement the table with geometry masks instead of a filter.
#[inline]
pub fn blocking_mask(origin: PrimClass) -> u32 {
    PrimClass::ALL.into_iter().filter(|&h| blocks(origin, h)).fold(0, |m, h| m | h.bit())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_matches_the_note() {
        use PrimClass::*;
        assert!(blocks(Synthetic, Synthetic));
        assert!(blocks(Synthetic, Support));
        assert!(!blocks(Synthetic, Environment));
        assert!(blocks(Support, Synthetic));
        assert!(!blocks(Support, Support));
        assert!(!blocks(Support, Environment));
        assert!(blocks(Synthetic, Captured));
        assert!(!blocks(Support, Captured));
        assert_eq!(blocking_mask(Synthetic), 0b1011);
        assert_eq!(blocking_mask(Support), 0b001);
    }

    #[test]
    fn names_round_trip() {
        for c in PrimClass::IN_FILES {
            assert_eq!(c.name().parse::<PrimClass>().unwrap(), c);
        }
        for c in PrimClass::ALL {
            assert_eq!(PrimClass::from_u32(c as u32), Some(c));
        }
        for bad in ["floor", "captured"] {
            let e = bad.parse::<PrimClass>().unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("synthetic, support, environment"), "{e}");
        }
        assert_eq!(PrimClass::from_u32(4), None);
    }
}
