//! Tracks: values keyed at increasing frames, held before the first key and after the last,
//! interpolated linearly or smoothly (Catmull-Rom tangents) in between, and rotations slerped at
//! the same pace. What an animated field of a scene ([`super::animation`]) or a tracked camera
//! ([`super::chan`]) holds.

use std::ops::{Add, Mul, Sub};

use glam::{Quat, Vec3};

/// How a track passes between its keys.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Interpolation {
    /// Straight from key to key.
    Linear,
    /// A cubic through the keys with Catmull-Rom tangents (the finite difference of the
    /// neighbouring keys over their frames), so speed changes smoothly; one-sided at the ends.
    #[default]
    Smooth,
}

/// Values a track can interpolate as a cubic.
pub trait Keyable: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<f32, Output = Self> {}
impl Keyable for f32 {}
impl Keyable for Vec3 {}

/// Values at increasing frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Track<T> {
    frames: Vec<f64>,
    values: Vec<T>,
    interpolation: Interpolation,
}

/// Where a frame falls among a track's keys: on or beyond one key, or between keys `i` and `i + 1`.
enum Place {
    Key(usize),
    Between(usize, f32),
}

impl<T: Copy> Track<T> {
    /// A track from keys already checked to be at finite, strictly increasing frames.
    pub fn new(keys: Vec<(f64, T)>, interpolation: Interpolation) -> Track<T> {
        let (frames, values) = keys.into_iter().unzip();
        Track { frames, values, interpolation }
    }

    fn place(&self, frame: f64) -> Place {
        let n = self.frames.len();
        if n == 1 || frame <= self.frames[0] {
            return Place::Key(0);
        }
        if frame >= self.frames[n - 1] {
            return Place::Key(n - 1);
        }
        let i = self.frames.partition_point(|&f| f <= frame) - 1;
        let t = (frame - self.frames[i]) / (self.frames[i + 1] - self.frames[i]);
        if t == 0.0 { Place::Key(i) } else { Place::Between(i, t as f32) }
    }

    /// The frames the keys are at.
    pub fn frames(&self) -> &[f64] {
        &self.frames
    }

    /// The keys' values.
    pub fn values(&self) -> &[T] {
        &self.values
    }

    /// The same keys with `f` of each value.
    pub fn map<U: Copy>(&self, f: impl Fn(T) -> U) -> Track<U> {
        Track {
            frames: self.frames.clone(),
            values: self.values.iter().map(|&v| f(v)).collect(),
            interpolation: self.interpolation,
        }
    }
}

impl<T: Keyable> Track<T> {
    /// The value at `frame`.
    pub fn at(&self, frame: f64) -> T {
        let (i, t) = match self.place(frame) {
            Place::Key(i) => return self.values[i],
            Place::Between(i, t) => (i, t),
        };
        let (p0, p1) = (self.values[i], self.values[i + 1]);
        if self.interpolation == Interpolation::Linear {
            return p0 + (p1 - p0) * t;
        }
        // Cubic Hermite on the segment, tangents in value per segment length.
        let (f0, f1) = (self.frames[i], self.frames[i + 1]);
        let tangent = |k: usize| -> T {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(self.frames.len() - 1));
            let slope = (self.values[b] - self.values[a]) * (1.0 / (self.frames[b] - self.frames[a]) as f32);
            slope * (f1 - f0) as f32
        };
        let (m0, m1) = (tangent(i), tangent(i + 1));
        let (t2, t3) = (t * t, t * t * t);
        p0 * (2.0 * t3 - 3.0 * t2 + 1.0) + m0 * (t3 - 2.0 * t2 + t) + p1 * (3.0 * t2 - 2.0 * t3) + m1 * (t3 - t2)
    }
}

impl Track<Quat> {
    /// The rotation at `frame`: the shorter slerp between the neighbouring keys, at the pace of
    /// the track's interpolation.
    pub fn rotation_at(&self, frame: f64) -> Quat {
        match self.place(frame) {
            Place::Key(i) => self.values[i],
            Place::Between(i, t) => {
                let t = match self.interpolation {
                    Interpolation::Linear => t,
                    // The pace a smooth track through 0, 1, 2, … at the same frames keeps, so
                    // that a rotation keeps step with a translation keyed at the same frames
                    // (a rolling ball rolls): linear with evenly spaced keys, smooth where
                    // the spacing changes.
                    Interpolation::Smooth => {
                        let pace = Track::new(
                            self.frames.iter().enumerate().map(|(k, &f)| (f, k as f32)).collect(),
                            Interpolation::Smooth,
                        );
                        (pace.at(frame) - i as f32).clamp(0.0, 1.0)
                    }
                };
                self.values[i].slerp(self.values[i + 1], t).normalize()
            }
        }
    }
}

/// The largest frame number (in magnitude) a key or a range may name: 10⁷, days of footage at
/// 60 fps, and far inside what an `f64` frame and a `####` file name hold exactly.
pub const MAX_FRAME: i64 = 10_000_000;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_track_interpolates_and_holds() {
        let t = Track::new(vec![(1.0, 0.0f32), (3.0, 4.0), (5.0, 0.0)], Interpolation::Linear);
        assert_eq!(t.at(0.0), 0.0);
        assert_eq!(t.at(2.0), 2.0);
        assert_eq!(t.at(3.0), 4.0);
        assert_eq!(t.at(4.5), 1.0);
        assert_eq!(t.at(9.0), 0.0);
    }

    #[test]
    fn smooth_track_passes_through_keys_and_is_exact_on_a_line() {
        // Catmull-Rom reproduces a linear motion exactly, even with unequal key spacing.
        let t = Track::new(vec![(0.0, 0.0f32), (1.0, 2.0), (4.0, 8.0), (5.0, 10.0)], Interpolation::Smooth);
        for f in [0.0, 0.5, 1.0, 2.5, 3.9, 4.0, 4.7, 5.0] {
            assert!((t.at(f) - 2.0 * f as f32).abs() < 1e-5, "frame {f}: {}", t.at(f));
        }
        // And it is smooth where linear is not: the speed is continuous across a key.
        let s = Track::new(vec![(0.0, 0.0f32), (1.0, 1.0), (2.0, 0.0)], Interpolation::Smooth);
        let l = Track::new(vec![(0.0, 0.0f32), (1.0, 1.0), (2.0, 0.0)], Interpolation::Linear);
        let speed = |t: &Track<f32>, f: f64| (t.at(f + 1e-3) - t.at(f - 1e-3)) / 2e-3;
        assert!((speed(&s, 0.999) - speed(&s, 1.001)).abs() < 0.05);
        assert!((speed(&l, 0.999) - speed(&l, 1.001)).abs() > 1.9);
    }

    #[test]
    fn rotation_slerps_the_short_way() {
        let a = Quat::from_rotation_z(0.0);
        let b = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let t = Track::new(vec![(0.0, a), (10.0, -b)], Interpolation::Linear);
        let half = t.rotation_at(5.0) * Vec3::X;
        let want = Quat::from_rotation_z(std::f32::consts::FRAC_PI_4) * Vec3::X;
        assert!((half - want).length() < 1e-5, "{half} vs {want}");
    }
}
