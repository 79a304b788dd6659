//! The paper's 11 semantic plane classes (ScanNet canonical mapping of the reference implementation,
//! `planemvs_reference.md` §5.3), with id 0 for "no plane / non-planar".

use serde::{Deserialize, Serialize};

/// A semantic plane class. The numeric id (`as u8`) is the reference's label: canonical id + 1,
/// 0 = background / non-planar.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum PlaneClass {
    /// Wall.
    Wall = 1,
    /// Chair (seat and back faces).
    Chair = 2,
    /// Floor.
    Floor = 3,
    /// Door.
    Door = 4,
    /// Window (and blinds).
    Window = 5,
    /// Desk and table (also counter, nightstand, stool, bench in the reference mapping).
    Table = 6,
    /// Box and bin.
    Box = 7,
    /// Bed and sofa (pillow, ottoman, mattress).
    BedSofa = 8,
    /// Picture.
    Picture = 9,
    /// Monitor, TV, screen.
    Monitor = 10,
    /// Cabinet, drawer, dresser, refrigerator, chest.
    Cabinet = 11,
}

/// Number of plane classes (ids 1..=NUM_CLASSES).
pub const NUM_CLASSES: usize = 11;

/// An upward-facing level surface less than this above the floor is floor, metres.
pub const FLOOR_HEIGHT_M: f64 = 0.15;

impl PlaneClass {
    /// Every class, in id order.
    pub const ALL: [PlaneClass; NUM_CLASSES] = [
        Self::Wall,
        Self::Chair,
        Self::Floor,
        Self::Door,
        Self::Window,
        Self::Table,
        Self::Box,
        Self::BedSofa,
        Self::Picture,
        Self::Monitor,
        Self::Cabinet,
    ];

    /// The class of a numeric id (1..=11); `None` for 0 or anything else.
    pub fn from_id(id: u8) -> Option<Self> {
        Self::ALL.get(usize::from(id).checked_sub(1)?).copied()
    }

    /// The class of an upward-facing level surface `height_m` above the floor by the usual
    /// furniture heights: floor, box top, seat (a bed or sofa where `large_seat`, else a chair),
    /// table top, cabinet or counter top.
    pub fn of_level_surface(height_m: f64, large_seat: bool) -> Self {
        if height_m < FLOOR_HEIGHT_M {
            Self::Floor
        } else if height_m < 0.35 {
            Self::Box
        } else if height_m < 0.6 {
            if large_seat {
                Self::BedSofa
            } else {
                Self::Chair
            }
        } else if height_m < 0.95 {
            Self::Table
        } else {
            Self::Cabinet
        }
    }

    /// Numeric id, 1..=11.
    pub fn id(self) -> u8 {
        self as u8
    }

    /// Human name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Wall => "wall",
            Self::Chair => "chair",
            Self::Floor => "floor",
            Self::Door => "door",
            Self::Window => "window",
            Self::Table => "desk & table",
            Self::Box => "box & bin",
            Self::BedSofa => "bed & sofa",
            Self::Picture => "picture",
            Self::Monitor => "monitor & screen",
            Self::Cabinet => "cabinet & counter",
        }
    }

    /// A fixed display colour (RGB) per class, shared by Rerun, overlays and PLY export.
    pub fn colour(self) -> [u8; 3] {
        match self {
            Self::Wall => [174, 199, 232],
            Self::Chair => [188, 189, 34],
            Self::Floor => [152, 223, 138],
            Self::Door => [214, 39, 40],
            Self::Window => [197, 176, 213],
            Self::Table => [255, 152, 150],
            Self::Box => [148, 103, 189],
            Self::BedSofa => [140, 86, 75],
            Self::Picture => [196, 156, 148],
            Self::Monitor => [23, 190, 207],
            Self::Cabinet => [31, 119, 180],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_round_trip_and_zero_is_no_class() {
        for c in PlaneClass::ALL {
            assert_eq!(PlaneClass::from_id(c.id()), Some(c));
        }
        assert_eq!(PlaneClass::from_id(0), None);
        assert_eq!(PlaneClass::from_id(12), None);
        assert_eq!(PlaneClass::Floor.id(), 3);
    }
}
