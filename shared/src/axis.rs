//! The two axes of the roll's motion.

/// An axis of the work roll: horizontal (x, mode 1) or vertical (y, mode 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    /// x: along the strip, mode 1.
    Horizontal,
    /// y: the roll gap, mode 2.
    Vertical,
}

crate::words!(Axis { Vertical => "vertical", Horizontal => "horizontal" });

impl Axis {
    /// Index into per-axis arrays: 0 horizontal, 1 vertical.
    pub const fn index(self) -> usize {
        match self {
            Self::Horizontal => 0,
            Self::Vertical => 1,
        }
    }
}
