//! The corners of a scan's walls where a short face stands out towards the laser, a door
//! jamb's base: the shadow behind a wall thins towards them.
//!
//! A jamb is a fin a few centimetres thick standing out of a corridor wall. Seen from down the
//! corridor, the shadows at its base (the space behind a wall, scored as seen: behind its face,
//! and behind the corner itself) reach past the fin over the stretch of corridor wall just
//! beyond it, which the jamb hid. A later scan, nearer, sees more of that stretch, and its
//! points there, on space the map calls seen with no wall, are pulled forward to where the map
//! saw the wall again: a few millimetres a match (on hall-ring with perfect odometry and a scan
//! every second, the path came out 0.76 % long). Behind a room's corner (two long walls), or a
//! wall's end seen past its corner (which points at the laser), the shadow is wall and stays.

use crate::likelihood::Segment;

/// The turn that makes a corner: a quarter turn's half (radians).
const TURN: f64 = std::f64::consts::FRAC_PI_4;

/// How far along the wall either side of a vertex its turn is measured, and how near two
/// corners may be (the sharper one stands), in metres: a few times the laser's noise, so
/// that a straight wall's noise does not turn it.
const REACH: f64 = 0.10;

/// ... or farther, at this much a metre of range, where a laser's noise grows (a URG's is 1 % of
/// the range).
const REACH_PER_M: f64 = 0.04;

/// The longest face, from a corner to the next corner or the end of its wall, that makes the
/// corner a jamb's base (metres): a jamb, a shelf's end, a pillar standing out of a wall. A
/// room's walls are longer.
const SHORT_FACE: f64 = 0.5;

/// The jamb corners of a scan's walls, and the segments near them.
#[derive(Debug, Clone, Default)]
pub(crate) struct Corners {
    /// Each segment's jamb corner, when it lies next to one (between it and the next corner).
    corner: Vec<Option<[f64; 2]>>,
}

impl Corners {
    /// The jamb corners of the walls `segments` seen from `laser`, as the mapper's wall
    /// segments come: in beam order, a segment that begins where the one before it ends
    /// continues its polyline (a segment of length zero is a lone reading, a polyline of its
    /// own). A corner is a vertex where the polyline turns by more than [`TURN`] (see
    /// `vertex_corners`); a jamb corner is one that opens towards the laser with a face no
    /// longer than [`SHORT_FACE`] on either side of it.
    pub(crate) fn of(segments: &[Segment], laser: [f64; 2]) -> Corners {
        let mut corner = vec![None; segments.len()];
        // The polylines: their first segment, and their vertices.
        let mut first = 0;
        let mut vertices: Vec<[f64; 2]> = Vec::new();
        for (i, &(a, b)) in segments.iter().enumerate() {
            let continues = i > 0 && a != b && segments[i - 1].1 == a && segments[i - 1].0 != a;
            if !continues {
                mark_jambs(&vertices, laser, &mut corner[first..i]);
                first = i;
                vertices.clear();
                vertices.push(a);
            }
            if a != b {
                vertices.push(b);
            }
        }
        mark_jambs(&vertices, laser, &mut corner[first..]);
        Corners { corner }
    }

    /// How far `p`, on segment `segment`, is from the jamb corner next to it (infinite when
    /// there is none).
    pub(crate) fn distance(&self, segment: usize, p: [f64; 2]) -> f64 {
        self.corner[segment].map_or(f64::INFINITY, |c| (c[0] - p[0]).hypot(c[1] - p[1]))
    }
}

/// Marks `corner[j]` for the segments of a polyline (segment `j` from vertex `j` to `j + 1`; a
/// lone reading has one vertex and one segment) next to one of its jamb corners: between it
/// and the corner or end of the polyline before and after it.
fn mark_jambs(vertices: &[[f64; 2]], laser: [f64; 2], corner: &mut [Option<[f64; 2]>]) {
    let corners = vertex_corners(vertices, laser);
    let length = |range: std::ops::Range<usize>| -> f64 {
        vertices[range].windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
    };
    for (k, &(i, open)) in corners.iter().enumerate() {
        if !open {
            continue;
        }
        let before = if k > 0 { corners[k - 1].0 } else { 0 };
        let after = corners.get(k + 1).map_or(vertices.len() - 1, |c| c.0);
        let pieces = [(before, i), (i, after)];
        let short = pieces.iter().any(|&(from, to)| to > from && length(from..to + 1) <= SHORT_FACE);
        if !short {
            continue;
        }
        for (from, to) in pieces {
            for c in &mut corner[from..to] {
                c.get_or_insert(vertices[i]);
            }
        }
    }
}

/// The corners among a polyline's `vertices`, in order: each one's index and whether it opens
/// towards the `laser`. A vertex's turn is measured between the mean of the vertices a reach
/// to twice that before it, the mean of those within half a reach of it, and the mean of those
/// a reach to twice that after it, the reach [`REACH`] or [`REACH_PER_M`] of the vertex's
/// range, whichever is more: a URG's readings 4.5 m off are 3 cm apart with 2 cm of noise, and
/// single readings 10 cm either side turned a straight wall there by more than a quarter turn's
/// half at one vertex in a hundred.
fn vertex_corners(vertices: &[[f64; 2]], laser: [f64; 2]) -> Vec<(usize, bool)> {
    let gap = |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]).hypot(b[1] - a[1]);
    // Squared, to compare (a square root per vertex walked was a tenth of a dense log's work).
    let gap2 = |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2);
    // The means of the vertices from `i` on (`step` 1) or back (`step` -1) whose distance from
    // vertex `i` is under `reach / 2`, up to the first that is not, and from `reach` to
    // `2 * reach`, up to the first that is farther: one walk for both.
    let means = |i: usize, step: isize, reach: f64| -> Option<([f64; 2], [f64; 2])> {
        let (mut near, mut far) = (([0.0, 0.0], 0.0), ([0.0, 0.0], 0.0));
        let mut near_open = true;
        let (half2, reach2, twice2) = ((reach / 2.0).powi(2), reach * reach, (2.0 * reach).powi(2));
        let mut j = i as isize;
        while j >= 0 && (j as usize) < vertices.len() {
            let p = vertices[j as usize];
            let d2 = gap2(vertices[i], p);
            if d2 >= twice2 {
                break;
            }
            if d2 < half2 && near_open {
                near = ([near.0[0] + p[0], near.0[1] + p[1]], near.1 + 1.0);
            } else {
                near_open = false;
            }
            if d2 >= reach2 {
                far = ([far.0[0] + p[0], far.0[1] + p[1]], far.1 + 1.0);
            }
            j += step;
        }
        let mean = |(sum, n): ([f64; 2], f64)| [sum[0] / n, sum[1] / n];
        (near.1 > 0.0 && far.1 > 0.0).then(|| (mean(near), mean(far)))
    };
    // Each vertex's turn, where the polyline reaches far enough either side of it.
    let mut turns: Vec<(usize, f64, bool)> = Vec::new();
    for (i, &vertex) in vertices.iter().enumerate() {
        let reach = REACH.max(REACH_PER_M * gap(laser, vertex));
        let (Some((before, u)), Some((after, w))) = (means(i, -1, reach), means(i, 1, reach)) else {
            continue;
        };
        // About the vertex: the mean of its two sides' means (each counts the vertex).
        let v = [(before[0] + after[0]) / 2.0, (before[1] + after[1]) / 2.0];
        let (ax, ay, bx, by) = (v[0] - u[0], v[1] - u[1], w[0] - v[0], w[1] - v[1]);
        let turn = (ax * by - ay * bx).atan2(ax * bx + ay * by).abs();
        if turn > TURN {
            // Open towards the laser: the corner and the laser either side of the chord.
            let side = |p: [f64; 2]| (w[0] - u[0]) * (p[1] - u[1]) - (w[1] - u[1]) * (p[0] - u[0]);
            turns.push((i, turn, side(v) * side(laser) < 0.0));
        }
    }
    turns
        .iter()
        .filter(|&&(i, t, _)| {
            !turns.iter().any(|&(j, s, _)| {
                j != i && gap(vertices[i], vertices[j]) < REACH && (s > t || (s == t && j < i))
            })
        })
        .map(|&(i, _, open)| (i, open))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Where the laser is, in the frame of the walls below.
    const LASER: [f64; 2] = [0.0, 0.0];

    /// Segments joining `points` end to end.
    fn polyline(points: &[[f64; 2]]) -> Vec<Segment> {
        points.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Points every `step` along the straight line from `a` to `b`, `b` left out.
    fn line(a: [f64; 2], b: [f64; 2], step: f64) -> Vec<[f64; 2]> {
        let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / step).round() as usize;
        (0..n)
            .map(|i| {
                let t = i as f64 / n as f64;
                [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
            })
            .collect()
    }

    /// Points every 2 cm along a wall from `a` to `corner` and on to `b`, `b` included.
    fn bent(a: [f64; 2], corner: [f64; 2], b: [f64; 2]) -> Vec<[f64; 2]> {
        let mut points = line(a, corner, 0.02);
        points.extend(line(corner, b, 0.02));
        points.push(b);
        points
    }

    /// A corridor wall, a door jamb standing 25 cm out of it, seen from down the corridor: the
    /// jamb's base is a jamb corner, and both the jamb's face and the wall before it are
    /// measured from it; a straight wall has none.
    #[test]
    fn a_jambs_base_is_a_jamb_corner() {
        let segments = polyline(&bent([1.0, 1.0], [3.0, 1.0], [3.0, 0.75]));
        let corners = Corners::of(&segments, LASER);
        let last = segments.len() - 1;
        assert!((corners.distance(last, [3.0, 0.75]) - 0.25).abs() < 0.021);
        assert!(corners.distance(last, [3.0, 1.0]) < 0.021);
        assert!((corners.distance(0, [1.0, 1.0]) - 2.0).abs() < 0.021);

        let straight = polyline(&line([0.0, 0.0], [4.0, 0.3], 0.03));
        let none = Corners::of(&straight, LASER);
        assert!((0..straight.len()).all(|i| none.distance(i, straight[i].0).is_infinite()));
    }

    /// A room's corner between two long walls is no jamb's; nor is a lone reading; a jamb's
    /// face on a wall the beams did not join to the room is measured from its own base.
    #[test]
    fn a_rooms_corner_is_no_jambs() {
        let mut segments = polyline(&bent([0.0, 0.0], [1.0, 0.0], [1.0, 1.0]));
        let from = segments.len();
        segments.push(([5.0, 5.0], [5.0, 5.0]));
        segments.extend(polyline(&bent([6.0, 1.0], [7.0, 1.0], [7.0, 0.6])));
        let corners = Corners::of(&segments, LASER);
        assert!((0..=from).all(|i| corners.distance(i, segments[i].0).is_infinite()));
        let end = segments.len() - 1;
        assert!((corners.distance(end, [7.0, 0.62]) - 0.38).abs() < 0.021);
        assert!((corners.distance(from + 1, [6.0, 1.0]) - 1.0).abs() < 0.021);
    }

    /// A wall's end, 10 cm thick, seen from past its end (through glass, say): the corner points
    /// at the laser, the wall is behind both faces, and they keep their shadow.
    #[test]
    fn a_walls_end_is_no_jamb() {
        let segments = polyline(&bent([1.0, 1.0], [3.0, 1.0], [3.0, 1.1]));
        let corners = Corners::of(&segments, [4.0, 0.0]);
        assert!((0..segments.len()).all(|i| corners.distance(i, segments[i].1).is_infinite()));
    }

    /// A straight wall 4-5 m off, its readings 3 cm apart with a URG's 2 cm of noise: no
    /// corners, where single readings 10 cm either side turned it by more than 45° at many.
    #[test]
    fn a_noisy_wall_far_off_has_no_corners() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.02).unwrap();
        let mut found = 0;
        for _ in 0..50 {
            // Readings along the beams, each range off by the noise.
            let points: Vec<[f64; 2]> = line([4.5, -1.0], [4.5, 1.0], 0.03)
                .into_iter()
                .map(|p| {
                    let r = p[0].hypot(p[1]);
                    let k = 1.0 + noise.sample(&mut rng) / r;
                    [p[0] * k, p[1] * k]
                })
                .collect();
            let corners = vertex_corners(&points, LASER);
            found += corners.len();
        }
        assert_eq!(found, 0);
    }

    proptest! {
        /// Any segments, garbage included: a distance for every one, never a panic.
        #[test]
        fn any_segments_have_distances(
            raw in proptest::collection::vec((-10.0..10.0f64, -10.0..10.0f64, 0u8..4), 0..60)
        ) {
            // Each point either continues the polyline, starts a new one or is a lone reading.
            let mut segments: Vec<Segment> = Vec::new();
            let mut last: Option<[f64; 2]> = None;
            for (x, y, kind) in raw {
                let p = [x, y];
                match (kind, last) {
                    (0, _) | (_, None) => segments.push((p, p)),
                    (_, Some(q)) => segments.push((q, p)),
                }
                last = Some(p);
            }
            let corners = Corners::of(&segments, LASER);
            for (i, s) in segments.iter().enumerate() {
                let d = corners.distance(i, s.0);
                prop_assert!(d >= 0.0);
            }
        }
    }
}
