//! A test room: its walls, a scan of it and its fields, for the mapper's unit tests.

use rfidbot_msgs::Pose2;

use super::MapperOptions;
use crate::likelihood::{LikelihoodField, Segment};

/// The room's field (every wall seen from `at`), its coarse field, the scan from `at`, and
/// the default options it was built with.
pub(super) fn room_fields(at: Pose2) -> (LikelihoodField, LikelihoodField, Vec<[f64; 2]>, MapperOptions) {
    let (walls, scan) = room_seen_from(at);
    let o = MapperOptions::default();
    let (field, coarse) = fields_seen_from(&walls, at, &o);
    (field, coarse, scan, o)
}

/// The field of `walls` (every one seen from `at`) at the options' cells, and its coarse field.
pub(super) fn fields_seen_from(
    walls: &[[f64; 2]],
    at: Pose2,
    o: &MapperOptions,
) -> (LikelihoodField, LikelihoodField) {
    let rays: Vec<Segment> = walls.iter().map(|w| ([at.x, at.y], *w)).collect();
    let field = LikelihoodField::new(walls, o.resolution, o.sigma, 1.5).with_unknown(&rays);
    let coarse = field.max_pooled(4);
    (field, coarse)
}

/// World points as a scan from `at` sees them: in its frame, with about a centimetre of range
/// noise (the same every run).
pub(super) fn view_from(at: Pose2, points: impl Iterator<Item = [f64; 2]>) -> Vec<[f64; 2]> {
    let inverse = at.inverse();
    points
        .enumerate()
        .map(|(i, w)| {
            let jitter = 0.012 * (i as f64 * 2.7).sin();
            let p = inverse.compose(&Pose2::new(w[0], w[1], 0.0));
            let r = p.x.hypot(p.y);
            [p.x * (1.0 + jitter / r), p.y * (1.0 + jitter / r)]
        })
        .collect()
}

/// Walls of an irregular room (every half cell), and the robot-frame view of them from `at`.
pub(super) fn room_seen_from(at: Pose2) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let corners: [[f64; 2]; 7] =
        [[0.0, 0.0], [6.0, 0.0], [6.0, 2.0], [4.0, 2.0], [4.0, 4.5], [0.0, 4.5], [0.0, 0.0]];
    let mut walls = Vec::new();
    for pair in corners.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.025).ceil() as usize;
        walls.extend((0..n).map(|i| {
            let t = i as f64 / n as f64;
            [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
        }));
    }
    let seen = view_from(at, walls.iter().step_by(2).copied());
    (walls, seen)
}
