//! Occupancy grid maps as ROS's `map_server` stores them: a greyscale image (PGM) and a YAML
//! file with its resolution, origin and thresholds.
//!
//! [`GridGeometry`] is the one place where world coordinates (metres, `map` frame) and cell
//! indices convert. Cell `(col, row)` has row 0 at the bottom (smallest y), as in ROS; the
//! image's first line is the top row.

mod geometry;
mod map;
mod yaml;

pub use geometry::{CellLocator, GridGeometry, floor_index};
pub use map::{Cell, MapError, MapMode, OccupancyMap};
pub use yaml::MapYaml;
