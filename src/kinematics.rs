//! The cable robot: inverse and forward kinematics of the point robot and the box robot.
//!
//! Four poles stand at the corners of a `B × D` rectangle (x along the breadth B, y along the
//! depth D); a pulley sits on each at height H:
//!
//! ```text
//! P1 = (0, 0, H)   P2 = (0, D, H)   P3 = (B, D, H)   P4 = (B, 0, H)
//! ```
//!
//! Cable `Li` runs from `Pi` to the robot and onto a drum of radius r, so its length changes by
//! `r·Δθ_i` when the drum turns by `Δθ_i`. Every move starts at the *home* position, so a
//! rotation is always measured from home: `Δθ_i = (L_i − L_i⁰) / r`. Index 0 of
//! [`CableLengths`] and [`DrumRotations`] is cable L1 (the data set's `theta0`), index 3 is
//! L4 (`theta3`).
//!
//! * **Point robot** ([`Robot::point`]): the four cables meet at one point; home is
//!   `(B/2, D/2, H)`, where every cable has length `L⁰ = ½·√(B² + D²)`.
//! * **Box robot** ([`Robot::with_box`], the paper's supplementary): a `2b × 2d × h` box whose
//!   top corners carry the cables; the position is the centre of its bottom face. It moves
//!   exactly like a point robot in the smaller frame `(B − 2b) × (D − 2d) × (H − h)` shifted by
//!   `(b, d, 0)`, and that is how it is computed, so `b = d = h = 0` gives bit-for-bit the
//!   point robot. Its home is the box centred under the pulleys with its top face at pulley
//!   height: bottom-face centre `(B/2, D/2, H − h)`, every cable `½·√((B − 2b)² + (D − 2d)²)`.
//!
//! Everything here is `no_std` and allocation-free: the same code runs on the host, in the
//! data-set generator and on the microcontroller. Impossible input is a [`KinematicsError`]
//! carrying the offending values, never a NaN.
//!
//! ```
//! use tflite_rs::kinematics::{Frame, Position, Robot, PAPER_DRUM_RADIUS};
//!
//! let robot = Robot::point(Frame::new(2.0, 3.0, 4.0)?, PAPER_DRUM_RADIUS)?;
//! let target = Position::new(0.5, 1.0, 1.5);
//! let rotations = robot.inverse(target)?;
//! let back = robot.forward(rotations)?;
//! assert!((back.x - target.x).abs() < 1e-12 && (back.z - target.z).abs() < 1e-12);
//! # Ok::<(), tflite_rs::kinematics::KinematicsError>(())
//! ```

use core::fmt;

/// The drum radius of the authors' data set, in metres (the paper's text also lists 0.009 and
/// 0.010, but only 0.008 was used).
pub const PAPER_DRUM_RADIUS: f64 = 0.008;

/// How far, relative to the frame's largest dimension, a position computed by
/// [`Robot::forward`] may fall outside the reach before it is an error, and how badly the
/// fourth cable may miss the point where the other three meet (`1e-9` of a 6.5 m frame is
/// 6.5 nm: far below anything a drum can do, far above rounding). The fourth cable is compared
/// on squares, `|L4² − ℓ²| ≤ 2·ε·Lmax` (ℓ the length it needs, Lmax the longest cable any
/// reachable position needs): a length error of `ε·2Lmax/(L4 + ℓ)`, at least `ε`, larger near a
/// pulley, where the height is only known to about `√ε` anyway.
pub const MEET_TOLERANCE: f64 = 1e-9;

/// Rounding slack, relative to the squared longest cable, below which a negative `(H − z)²` in
/// the forward kinematics is taken as 0 (the robot is at pulley height) rather than an error.
const HEIGHT_ROUNDING: f64 = 1e-12;

/// Shows a number the way `{}` does (shortest round trip: `0.5`, `-2`, `NaN`), but in
/// scientific notation when it is huge or tiny, so a hostile `1e200` does not become a
/// 200-digit message.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shown(pub(crate) f64);

impl fmt::Display for Shown {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let magnitude = self.0.abs();
        if magnitude != 0.0 && magnitude.is_finite() && !(1e-5..1e16).contains(&magnitude) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// A Cartesian axis, used to say where an error is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// x, along the breadth B.
    X,
    /// y, along the depth D.
    Y,
    /// z, up, along the height H.
    Z,
}

impl Axis {
    /// The frame dimension along this axis: `"breadth B"`, `"depth D"` or `"height H"`.
    pub fn frame_dimension(self) -> &'static str {
        match self {
            Axis::X => "breadth B",
            Axis::Y => "depth D",
            Axis::Z => "height H",
        }
    }

    /// The box-body dimension along this axis: `"half-breadth b"`, `"half-depth d"`,
    /// `"height h"`.
    pub fn body_dimension(self) -> &'static str {
        match self {
            Axis::X => "half-breadth b",
            Axis::Y => "half-depth d",
            Axis::Z => "height h",
        }
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
        })
    }
}

/// Why a kinematics computation is impossible. Every variant carries the values that made it
/// so; cable indices are 0-based like [`CableLengths`] (index 0 is cable L1, `theta0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KinematicsError {
    /// A frame dimension is zero, negative, infinite or NaN.
    InvalidFrame {
        /// Which dimension.
        axis: Axis,
        /// Its value, in metres.
        value: f64,
    },
    /// The drum radius is zero, negative, infinite or NaN.
    InvalidDrumRadius {
        /// Its value, in metres.
        value: f64,
    },
    /// A box-body dimension is negative, infinite or NaN.
    InvalidBody {
        /// Which dimension (X: half-breadth b, Y: half-depth d, Z: height h).
        axis: Axis,
        /// Its value, in metres.
        value: f64,
    },
    /// The box does not fit between the poles (`2b ≥ B`, `2d ≥ D`) or under the pulleys
    /// (`h ≥ H`).
    BodyLargerThanFrame {
        /// Along which axis.
        axis: Axis,
        /// The box's full extent along it (2b, 2d or h), in metres.
        body: f64,
        /// The frame's dimension along it, in metres.
        frame: f64,
    },
    /// A target coordinate is infinite or NaN.
    NonFiniteTarget {
        /// Which coordinate.
        axis: Axis,
        /// Its value.
        value: f64,
    },
    /// A target coordinate lies outside the space the robot can reach (`[0, B]`, `[0, D]`,
    /// `[0, H]` for the point robot; `[b, B − b]`, `[d, D − d]`, `[0, H − h]` for the box).
    TargetOutsideFrame {
        /// Which coordinate.
        axis: Axis,
        /// Its value, in metres.
        value: f64,
        /// The smallest value allowed.
        min: f64,
        /// The largest value allowed.
        max: f64,
    },
    /// A drum rotation is infinite or NaN.
    NonFiniteRotation {
        /// Which drum (0 = cable L1).
        cable: usize,
        /// Its value, in radians.
        value: f64,
    },
    /// A drum rotation would unwind a cable to a negative length.
    NegativeCableLength {
        /// Which cable (0 = L1).
        cable: usize,
        /// The resulting length `L⁰ + r·Δθ`, in metres.
        length: f64,
    },
    /// A drum rotation pays out more cable than any reachable position needs (more than the
    /// distance from a pulley to the far corner of the floor).
    CableTooLong {
        /// Which cable (0 = L1).
        cable: usize,
        /// The resulting length `L⁰ + r·Δθ`, in metres.
        length: f64,
        /// The longest cable any reachable position needs, in metres.
        max: f64,
    },
    /// The cables meet, but at a point the robot cannot be: outside the poles or below the
    /// floor (the forward counterpart of [`KinematicsError::TargetOutsideFrame`]).
    PositionOutsideFrame {
        /// Which coordinate.
        axis: Axis,
        /// Its value, in metres.
        value: f64,
        /// The smallest value allowed.
        min: f64,
        /// The largest value allowed.
        max: f64,
    },
    /// Cables L1, L2 and L3 are too short to meet below the pulleys: the point they would meet
    /// at needs `(H − z)² < 0`.
    CablesCannotMeet {
        /// The (negative) value of `(H − z)²`, in square metres.
        height_squared: f64,
    },
    /// Cables L1..L3 meet at a point, but the fourth cable (L4) does not reach it.
    InconsistentCable {
        /// Which cable (always 3, L4).
        cable: usize,
        /// Its length from the rotation, in metres.
        length: f64,
        /// The length it would need to reach the point where the others meet, in metres.
        expected: f64,
    },
}

impl fmt::Display for KinematicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use KinematicsError::*;
        match *self {
            InvalidFrame { axis, value } => write!(
                f,
                "frame {} must be a positive, finite length in metres, got {}",
                axis.frame_dimension(),
                Shown(value)
            ),
            InvalidDrumRadius { value } => write!(
                f,
                "drum radius r must be a positive, finite length in metres, got {}",
                Shown(value)
            ),
            InvalidBody { axis, value } => write!(
                f,
                "box {} must be a non-negative, finite length in metres, got {}",
                axis.body_dimension(),
                Shown(value)
            ),
            BodyLargerThanFrame { axis, body, frame } => {
                let (what, limit) = match axis {
                    Axis::X => ("2b", "breadth B"),
                    Axis::Y => ("2d", "depth D"),
                    Axis::Z => ("h", "height H"),
                };
                write!(
                    f,
                    "box does not fit in the frame along {axis}: {what} = {} m is not less than the {limit} = {} m",
                    Shown(body),
                    Shown(frame)
                )
            }
            NonFiniteTarget { axis, value } => {
                write!(f, "target {axis} must be a finite number, got {value}")
            }
            TargetOutsideFrame {
                axis,
                value,
                min,
                max,
            } => write!(
                f,
                "target {axis} = {} m is outside the reachable range [{}, {}] m",
                Shown(value),
                Shown(min),
                Shown(max)
            ),
            NonFiniteRotation { cable, value } => write!(
                f,
                "rotation of drum {} (theta{cable}) must be a finite number, got {value}",
                cable + 1
            ),
            NegativeCableLength { cable, length } => write!(
                f,
                "rotation of drum {} (theta{cable}) unwinds cable L{} to a negative length ({} m)",
                cable + 1,
                cable + 1,
                Shown(length)
            ),
            CableTooLong { cable, length, max } => write!(
                f,
                "rotation of drum {} (theta{cable}) pays cable L{} out to {} m, longer than the {} m any reachable position needs",
                cable + 1,
                cable + 1,
                Shown(length),
                Shown(max)
            ),
            PositionOutsideFrame {
                axis,
                value,
                min,
                max,
            } => write!(
                f,
                "the cables meet at {axis} = {} m, outside the reachable range [{}, {}] m",
                Shown(value),
                Shown(min),
                Shown(max)
            ),
            CablesCannotMeet { height_squared } => write!(
                f,
                "cables L1, L2, L3 cannot meet below the pulleys: (H - z)^2 would be {} m^2",
                Shown(height_squared)
            ),
            InconsistentCable {
                cable,
                length,
                expected,
            } => write!(
                f,
                "cable L{} is {} m long but the point where the other cables meet is {} m from its pulley",
                cable + 1,
                Shown(length),
                Shown(expected)
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for KinematicsError {}

/// The frame the robot hangs in: breadth B (x), depth D (y), height of the pulleys H (z), in
/// metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// B, the distance between the poles along x, in metres.
    pub breadth: f64,
    /// D, the distance between the poles along y, in metres.
    pub depth: f64,
    /// H, the height of the pulleys, in metres.
    pub height: f64,
}

impl Frame {
    /// A frame of breadth B, depth D and height H (metres), each positive and finite.
    pub fn new(breadth: f64, depth: f64, height: f64) -> Result<Frame, KinematicsError> {
        let frame = Frame {
            breadth,
            depth,
            height,
        };
        frame.validate()?;
        Ok(frame)
    }

    /// Checks that every dimension is positive and finite (the fields are public, so a frame
    /// built by hand is checked again wherever it is used).
    pub fn validate(&self) -> Result<(), KinematicsError> {
        for (axis, value) in [
            (Axis::X, self.breadth),
            (Axis::Y, self.depth),
            (Axis::Z, self.height),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(KinematicsError::InvalidFrame { axis, value });
            }
        }
        Ok(())
    }
}

/// A position in the frame, in metres: the point robot itself, or the centre of the box
/// robot's bottom face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// Along the breadth, in metres (0 at poles 1 and 2).
    pub x: f64,
    /// Along the depth, in metres (0 at poles 1 and 4).
    pub y: f64,
    /// Height above the ground, in metres.
    pub z: f64,
}

impl Position {
    /// The position `(x, y, z)`, in metres.
    pub const fn new(x: f64, y: f64, z: f64) -> Position {
        Position { x, y, z }
    }

    /// Euclidean distance to `other`, in metres.
    pub fn distance(&self, other: &Position) -> f64 {
        let (dx, dy, dz) = (self.x - other.x, self.y - other.y, self.z - other.z);
        libm::sqrt(dx * dx + dy * dy + dz * dz)
    }
}

/// The lengths of cables L1..L4 from their pulleys to the robot, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CableLengths(pub [f64; 4]);

/// The rotations of drums 1..4 (`theta0..theta3`) from the home position, in radians; positive
/// pays cable out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrumRotations(pub [f64; 4]);

/// The box robot's body (paper's supplementary): a `2b × 2d × h` box, cables on the corners of
/// its top face. All zero is the point robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxBody {
    /// b: half the box's extent along x, in metres.
    pub half_breadth: f64,
    /// d: half the box's extent along y, in metres.
    pub half_depth: f64,
    /// h: the box's height, in metres.
    pub height: f64,
}

impl BoxBody {
    /// The point robot's body: no extent at all.
    pub const POINT: BoxBody = BoxBody {
        half_breadth: 0.0,
        half_depth: 0.0,
        height: 0.0,
    };
}

/// A cable robot in its frame: the geometry needed for inverse and forward kinematics,
/// validated once at construction.
///
/// Internally the robot is a point robot in the *reduced* frame `(B − 2b, D − 2d, H − h)`;
/// positions are shifted by `(b, d, 0)` on the way in and out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    frame: Frame,
    drum_radius: f64,
    body: BoxBody,
    /// The frame the cables' attachment point moves in.
    reduced: Frame,
    /// L⁰: every cable's length at home.
    home_length: f64,
    /// The longest cable a reachable position needs (pulley to the far floor corner).
    max_length: f64,
}

impl Robot {
    /// The point robot of the paper: all four cables meet at one point.
    pub fn point(frame: Frame, drum_radius: f64) -> Result<Robot, KinematicsError> {
        Robot::with_box(frame, drum_radius, BoxBody::POINT)
    }

    /// The box robot of the paper's supplementary. The box must fit strictly inside the frame
    /// (`2b < B`, `2d < D`, `h < H`).
    pub fn with_box(
        frame: Frame,
        drum_radius: f64,
        body: BoxBody,
    ) -> Result<Robot, KinematicsError> {
        frame.validate()?;
        if !(drum_radius.is_finite() && drum_radius > 0.0) {
            return Err(KinematicsError::InvalidDrumRadius { value: drum_radius });
        }
        let parts = [
            (
                Axis::X,
                body.half_breadth,
                2.0 * body.half_breadth,
                frame.breadth,
            ),
            (Axis::Y, body.half_depth, 2.0 * body.half_depth, frame.depth),
            (Axis::Z, body.height, body.height, frame.height),
        ];
        for (axis, value, extent, limit) in parts {
            if !(value.is_finite() && value >= 0.0) {
                return Err(KinematicsError::InvalidBody { axis, value });
            }
            if extent >= limit {
                return Err(KinematicsError::BodyLargerThanFrame {
                    axis,
                    body: extent,
                    frame: limit,
                });
            }
        }
        let reduced = Frame {
            breadth: frame.breadth - 2.0 * body.half_breadth,
            depth: frame.depth - 2.0 * body.half_depth,
            height: frame.height - body.height,
        };
        // The subtraction can round to 0 only for a body within an ulp of the frame.
        for (axis, value) in [
            (Axis::X, reduced.breadth),
            (Axis::Y, reduced.depth),
            (Axis::Z, reduced.height),
        ] {
            if value <= 0.0 {
                let (extent, limit) = match axis {
                    Axis::X => (2.0 * body.half_breadth, frame.breadth),
                    Axis::Y => (2.0 * body.half_depth, frame.depth),
                    Axis::Z => (body.height, frame.height),
                };
                return Err(KinematicsError::BodyLargerThanFrame {
                    axis,
                    body: extent,
                    frame: limit,
                });
            }
        }
        let home_length =
            0.5 * libm::sqrt(reduced.breadth * reduced.breadth + reduced.depth * reduced.depth);
        let max_length = libm::sqrt(
            reduced.breadth * reduced.breadth
                + reduced.depth * reduced.depth
                + reduced.height * reduced.height,
        );
        if !max_length.is_finite() {
            // Squares of the frame overflow: no length in it could be computed.
            let (axis, value) = [
                (Axis::X, frame.breadth),
                (Axis::Y, frame.depth),
                (Axis::Z, frame.height),
            ]
            .into_iter()
            .fold(
                (Axis::X, 0.0),
                |best, (a, v)| if v > best.1 { (a, v) } else { best },
            );
            return Err(KinematicsError::InvalidFrame { axis, value });
        }
        Ok(Robot {
            frame,
            drum_radius,
            body,
            reduced,
            home_length,
            max_length,
        })
    }

    /// The frame (B, D, H).
    pub fn frame(&self) -> Frame {
        self.frame
    }

    /// The drum radius r, in metres.
    pub fn drum_radius(&self) -> f64 {
        self.drum_radius
    }

    /// The box body (all zero for the point robot).
    pub fn body(&self) -> BoxBody {
        self.body
    }

    /// Where every move starts and every rotation is measured from: `(B/2, D/2, H)` for the
    /// point robot, `(B/2, D/2, H − h)` for the box robot (box centred, top face at pulley
    /// height).
    pub fn home(&self) -> Position {
        Position {
            x: self.body.half_breadth + 0.5 * self.reduced.breadth,
            y: self.body.half_depth + 0.5 * self.reduced.depth,
            z: self.reduced.height,
        }
    }

    /// L⁰, the length of every cable at home, in metres: `½·√(B² + D²)` for the point robot,
    /// `½·√((B − 2b)² + (D − 2d)²)` for the box.
    pub fn home_cable_length(&self) -> f64 {
        self.home_length
    }

    /// The interval of each coordinate the robot can reach: `(min, max)` for x, y, z.
    pub fn reach(&self) -> [(f64, f64); 3] {
        let b = self.body.half_breadth;
        let d = self.body.half_depth;
        [
            (b, self.frame.breadth - b),
            (d, self.frame.depth - d),
            (0.0, self.reduced.height),
        ]
    }

    /// Checks the target and moves it into the reduced frame.
    fn reduce(&self, target: Position) -> Result<(f64, f64, f64), KinematicsError> {
        let coords = [
            (Axis::X, target.x),
            (Axis::Y, target.y),
            (Axis::Z, target.z),
        ];
        for ((axis, value), (min, max)) in coords.into_iter().zip(self.reach()) {
            if !value.is_finite() {
                return Err(KinematicsError::NonFiniteTarget { axis, value });
            }
            if value < min || value > max {
                return Err(KinematicsError::TargetOutsideFrame {
                    axis,
                    value,
                    min,
                    max,
                });
            }
        }
        // A target on the far edge, shifted, may round a hair past the reduced frame; the
        // squares below do not care, so no clamping is needed.
        Ok((
            target.x - self.body.half_breadth,
            target.y - self.body.half_depth,
            target.z,
        ))
    }

    /// Inverse kinematics, first half: the four cable lengths that put the robot at `target`.
    pub fn cable_lengths(&self, target: Position) -> Result<CableLengths, KinematicsError> {
        let (x, y, z) = self.reduce(target)?;
        let Frame {
            breadth: b,
            depth: d,
            height: h,
        } = self.reduced;
        let up = (h - z) * (h - z);
        let (near_x, far_x) = (x * x, (b - x) * (b - x));
        let (near_y, far_y) = (y * y, (d - y) * (d - y));
        Ok(CableLengths([
            libm::sqrt(near_x + near_y + up),
            libm::sqrt(near_x + far_y + up),
            libm::sqrt(far_x + far_y + up),
            libm::sqrt(far_x + near_y + up),
        ]))
    }

    /// Inverse kinematics: the drum rotations from home that put the robot at `target`,
    /// `Δθ_i = (L_i − L⁰) / r`.
    pub fn inverse(&self, target: Position) -> Result<DrumRotations, KinematicsError> {
        let CableLengths(lengths) = self.cable_lengths(target)?;
        Ok(DrumRotations(
            lengths.map(|l| (l - self.home_length) / self.drum_radius),
        ))
    }

    /// The cable lengths after `rotations` from home, `L_i = L⁰ + r·Δθ_i`; each must be finite,
    /// non-negative and no longer than the longest cable a reachable position needs.
    pub fn lengths_from_rotations(
        &self,
        rotations: DrumRotations,
    ) -> Result<CableLengths, KinematicsError> {
        let mut lengths = [0.0; 4];
        for (cable, (&theta, length)) in rotations.0.iter().zip(&mut lengths).enumerate() {
            if !theta.is_finite() {
                return Err(KinematicsError::NonFiniteRotation {
                    cable,
                    value: theta,
                });
            }
            *length = self.home_length + self.drum_radius * theta;
            if *length < 0.0 {
                return Err(KinematicsError::NegativeCableLength {
                    cable,
                    length: *length,
                });
            }
            let max = self.max_length * (1.0 + MEET_TOLERANCE);
            if *length > max {
                return Err(KinematicsError::CableTooLong {
                    cable,
                    length: *length,
                    max: self.max_length,
                });
            }
        }
        Ok(CableLengths(lengths))
    }

    /// Where cables L1..L3 meet, with `(H − z)²` before its square root:
    /// `x = (L2² − L3² + B²)/(2B)`, `y = (L1² − L2² + D²)/(2D)` in the reduced frame.
    fn meet(&self, lengths: &CableLengths) -> (f64, f64, f64, f64) {
        let [l1, l2, l3, _] = lengths.0;
        let Frame {
            breadth: b,
            depth: d,
            ..
        } = self.reduced;
        let (s1, s2, s3) = (l1 * l1, l2 * l2, l3 * l3);
        let x = (s2 - s3 + b * b) / (2.0 * b);
        let y = (s1 - s2 + d * d) / (2.0 * d);
        let height_squared = s1 - x * x - y * y;
        // Rounding in the squares (each at most the longest cable squared) may leave a tiny
        // negative number at pulley height.
        let slack = HEIGHT_ROUNDING * self.max_length * self.max_length;
        (x, y, height_squared, slack)
    }

    /// Converts reduced-frame coordinates back to the position of the robot.
    fn expand(&self, x: f64, y: f64, height_squared: f64) -> Position {
        Position {
            x: x + self.body.half_breadth,
            y: y + self.body.half_depth,
            z: self.reduced.height - libm::sqrt(height_squared.max(0.0)),
        }
    }

    /// Forward kinematics: where `rotations` from home put the robot. Cables L1..L3 fix the
    /// position (below the pulleys); cable L4 must reach it too, and the position must be one
    /// [`Robot::inverse`] accepts, both to within [`MEET_TOLERANCE`] of the frame's largest
    /// dimension (a position within that tolerance outside the reach is moved onto its edge,
    /// so `inverse(forward(θ)?)` never fails).
    ///
    /// Close to pulley height z is ill-conditioned (`H − z` is a square root of a
    /// difference of squares), so a rounding error ε in the lengths moves z by about
    /// `√(ε·L)` there; elsewhere the round trip is exact to ~1e-15 m.
    pub fn forward(&self, rotations: DrumRotations) -> Result<Position, KinematicsError> {
        let lengths = self.lengths_from_rotations(rotations)?;
        let (x, y, height_squared, slack) = self.meet(&lengths);
        let largest = self
            .frame
            .breadth
            .max(self.frame.depth)
            .max(self.frame.height);
        let tolerance = MEET_TOLERANCE * largest;
        let [reach_x, reach_y, reach_z] = self.reach();
        let shifted_x = x + self.body.half_breadth;
        let shifted_y = y + self.body.half_depth;
        // x and y first: once they are in reach, every square below is finite.
        let x_out = check_reach(Axis::X, shifted_x, reach_x, tolerance)?;
        let y_out = check_reach(Axis::Y, shifted_y, reach_y, tolerance)?;
        if height_squared < -slack {
            return Err(KinematicsError::CablesCannotMeet { height_squared });
        }
        let z = self.reduced.height - libm::sqrt(height_squared.max(0.0));
        let z_out = check_reach(Axis::Z, z, reach_z, tolerance)?;
        let position = Position::new(x_out, y_out, z_out);
        let b = self.reduced.breadth;
        let expected_squared = (b - x) * (b - x) + y * y + height_squared.max(0.0);
        let length = lengths.0[3];
        // Compared as squares: next to a pulley both lengths are square roots of rounding
        // noise, and the squares are what the cables' geometry actually fixes.
        let miss = length * length - expected_squared;
        if miss.abs() > 2.0 * tolerance * self.max_length {
            let expected = libm::sqrt(expected_squared);
            return Err(KinematicsError::InconsistentCable {
                cable: 3,
                length,
                expected,
            });
        }
        Ok(position)
    }

    /// Forward kinematics that never fails, for judging approximate rotations (a network's
    /// predictions): cables L1..L3 fix the position, L4 is ignored, a negative `(H − z)²` is
    /// clamped to 0 (the robot at pulley height) and negative cable lengths are used as they
    /// are (only their squares matter). The bool is true when the clamp hid a
    /// [`KinematicsError::CablesCannotMeet`] that [`Robot::forward`] would have returned.
    /// Non-finite rotations give a non-finite position.
    pub fn forward_clamped(&self, rotations: DrumRotations) -> (Position, bool) {
        let lengths = CableLengths(
            rotations
                .0
                .map(|theta| self.home_length + self.drum_radius * theta),
        );
        let (x, y, height_squared, slack) = self.meet(&lengths);
        (self.expand(x, y, height_squared), height_squared < -slack)
    }
}

/// `value` moved onto `[min, max]` if it lies within `tolerance` of it, else the error saying
/// where the cables meet.
fn check_reach(
    axis: Axis,
    value: f64,
    (min, max): (f64, f64),
    tolerance: f64,
) -> Result<f64, KinematicsError> {
    if (min - tolerance..=max + tolerance).contains(&value) {
        Ok(value.clamp(min, max))
    } else {
        Err(KinematicsError::PositionOutsideFrame {
            axis,
            value,
            min,
            max,
        })
    }
}
