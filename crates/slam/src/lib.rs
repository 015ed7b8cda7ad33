//! Grid SLAM for a planar laser with wheel odometry, as a pure library: scans, odometry and
//! their times come in as arguments; the same input gives the same map, bit for bit.
//!
//! Steps, per scan:
//! 1. Predict the pose from the previous one and the odometry of that very interval (no
//!    extrapolation of the previous motion: scans may be seconds and a metre apart), the
//!    odometry corrected by what [`calibration`] has learnt of its errors.
//! 2. Match the scan (thinned to the mean of its endpoints in each cell) against a likelihood
//!    field of the recent key scans (the local map; a value the map cannot vouch for is
//!    unknown, see [`likelihood`], and a wall's shadow is known only through its face, see
//!    [`faces`]; key scans are inserted
//!    into it as they come, and it is rebuilt every few or when the graph moves): a correlative search
//!    over a window, coarse then fine ([`matcher`]), then Gauss–Newton on the interpolated
//!    field weighed against the odometry's information. A poor match is searched again over
//!    headings up to a quarter turn away, in case the odometry failed.
//! 3. Add a node to the pose graph ([`graph`]) with the match as its edge to the previous one,
//!    its information the match's Hessian turned into the edge's frame (along a corridor the
//!    chain gives way, across it it does not); teach the calibration where the match measured
//!    the motion well.
//! 4. Look for a loop closure: the scan matched against the map of older scans near it, with a
//!    wider window; a match that scores well and pins both directions adds an edge; the graph
//!    is optimised with a robust (Cauchy) kernel, so a false closure pulls little.
//!
//! At the end ([`Mapper::finish`]) the key scans are cut into submaps (stretches of path), every
//! key scan half a metre apart is matched against the submaps of the other passes near it in a
//! narrow window, and the closures found join the graph before its last optimisation.
//!
//! [`occupancy`] renders the final map; [`quantize`] is the 2009 report's AutoQuantize;
//! [`eval`] scores trajectories (Kümmerle et al. 2009 relations; ATE against ground truth).

mod beams;
pub mod calibration;
mod cell_means;
mod corners;
pub mod distance;
pub mod eval;
pub mod faces;
pub mod graph;
pub mod likelihood;
mod local_field;
pub mod mapper;
pub mod matcher;
pub mod occupancy;
pub mod odometry_noise;
pub mod quantize;
pub mod raster;
pub mod uncertainty;

pub use mapper::{Mapper, MapperOptions, MapperStats, Submap};
