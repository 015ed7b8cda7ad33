//! Which way a wall's shadow may be scored from.
//!
//! Behind a wall's face the map marks a shadow seen, a few spreads deep, so that a reading whose
//! noise carried it through a wall seen head-on is scored (unknown, only the readings short of
//! the wall would count, and each match would be pulled forwards onto it). But a shadow is
//! only known from the side the map saw the face from. From the other side, a scan sees the
//! wall's far face, inside the shadow and a wall's thickness from the face the map saw: scored
//! there, it pulls the scan back by that thickness (through a doorway, at every room wall).
//!
//! So each cell seen only through shadows keeps the directions of the faces that cast them (the
//! faces' normals, pointing away from the map's laser), as bits of [`SECTORS`] sectors, and a
//! scan's point in it is scored only when its ray runs through one of those faces the same
//! way. A cell some beam crossed keeps no directions: any ray may score it.

/// The directions are told apart in this many sectors of the circle (a bit each).
pub const SECTORS: usize = 32;

/// Sectors either side of a ray's own whose faces it passes through: a quarter turn at the
/// sectors' centres. A ray less than a quarter turn from a face's normal (through the face,
/// however grazing) is in one of them whatever their quantization; one more than a sector's
/// width past a quarter turn (at the face's far side) is in none. A far face is seen at any
/// angle, through a doorway often at 20–30° to it; a grazing ray's reading a centimetre
/// behind the face the map saw must still count (32 sectors, not 16: there the wrong side
/// was told only from 22.5° on, and the right side's grazing rays from 67.5° were lost, and
/// with them loop closures along corridors). [`Ray::strict`] takes one sector fewer.
const THROUGH: usize = SECTORS / 4;

/// The sector of direction `(dx, dy)` (0 for no direction; some sector for not a number),
/// sector `k` holding the angles from `k / SECTORS` of a turn: told by comparisons, not an
/// arc tangent (every shadow and many points ask it).
pub fn sector(dx: f64, dy: f64) -> usize {
    // Eighths of a quadrant: the tangents of its 1/8, 2/8 and 3/8 from the nearer axis.
    const TAN: [f64; 3] = [0.198_912_367_379_658, 0.414_213_562_373_095, 0.668_178_637_919_298];
    const _: () = assert!(SECTORS == 32, "eight sectors a quadrant");
    let (ax, ay) = (dx.abs(), dy.abs());
    let (near, far, steep) = if ay <= ax { (ay, ax, false) } else { (ax, ay, true) };
    let k = TAN.iter().filter(|&&t| near > t * far).count();
    // The sector in the first quadrant, then mirrored into the direction's own.
    let q = if steep { 7 - k } else { k };
    match (dx >= 0.0, dy >= 0.0) {
        (true, true) => q,
        (false, true) => 15 - q,
        (false, false) => 16 + q,
        (true, false) => 31 - q,
    }
}

/// The bit of a face whose normal (away from the laser that saw it) is `(dx, dy)`.
pub fn face_bit(dx: f64, dy: f64) -> u32 {
    1 << sector(dx, dy)
}

/// The face bits a ray in each sector passes through, taking the faces up to `through`
/// sectors either side of its own.
const fn passes(through: usize) -> [u32; SECTORS] {
    let mut out = [0u32; SECTORS];
    let mut r = 0;
    while r < SECTORS {
        let mut d = 0;
        while d <= 2 * through {
            out[r] |= 1 << ((r + SECTORS + d - through) % SECTORS);
            d += 1;
        }
        r += 1;
    }
    out
}

/// [`passes`] at [`THROUGH`]: within a quarter turn and a sector's slack.
const PASSES: [u32; SECTORS] = passes(THROUGH);

/// [`passes`] a sector fewer: never past a quarter turn.
const PASSES_STRICT: [u32; SECTORS] = passes(THROUGH - 1);

/// A scan's ray, to tell which shadow cells it may score.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    passes: u32,
}

impl Ray {
    /// The ray in direction `(dx, dy)` (world frame; any length).
    pub fn new(dx: f64, dy: f64) -> Ray {
        Ray { passes: PASSES[sector(dx, dy)] }
    }

    /// The ray in direction `(dx, dy)`, passing only through faces less than a quarter turn
    /// from it whatever the sectors' quantization (those within a quarter turn less a sector
    /// always). A wall's near face seen at a grazing angle, where the map holds only its far
    /// face (seen from the room beyond, through a doorway), lies in the far face's shadow, a
    /// wall's thickness behind it; there [`new`](Self::new)'s slack (up to 101°), and chords
    /// bent a sector near a corner, score it and pull the scan back by that thickness. The
    /// price is a grazing reading a centimetre behind the face the map saw, 79–90° from its
    /// normal, left unscored: what a closure's checks count.
    pub fn strict(dx: f64, dy: f64) -> Ray {
        Ray { passes: PASSES_STRICT[sector(dx, dy)] }
    }

    /// Whether a point of this ray in a cell with face bits `faces` is scored: always in a
    /// cell a beam crossed (no bits), else when the ray passes through one of its faces.
    pub fn scores(self, faces: u32) -> bool {
        faces == 0 || faces & self.passes != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::TAU;

    fn direction(a: f64) -> (f64, f64) {
        (a.cos(), a.sin())
    }

    /// The angle between two directions, radians in 0..=π.
    fn between(a: f64, b: f64) -> f64 {
        (a - b).sin().atan2((a - b).cos()).abs()
    }

    proptest! {
        /// A ray less than a quarter turn from a face's normal passes through the face; one a
        /// sector's width past a quarter turn, or more, does not. A strict ray, a sector less:
        /// one less than a quarter turn less a sector's width passes, one past a quarter turn
        /// does not.
        #[test]
        fn a_ray_scores_a_shadow_cell_from_the_face_side_only(
            normal in -10.0f64..10.0,
            ray in -10.0f64..10.0,
        ) {
            let (nx, ny) = direction(normal);
            let (rx, ry) = direction(ray);
            let angle = between(normal, ray);
            let width = TAU / SECTORS as f64;
            for (r, slack) in [(Ray::new(rx, ry), width), (Ray::strict(rx, ry), 0.0)] {
                let scored = r.scores(face_bit(nx, ny));
                if angle < TAU / 4.0 + slack - width - 1e-9 {
                    prop_assert!(scored, "ray {angle:.3} rad from the normal is not scored");
                }
                if angle > TAU / 4.0 + slack + 1e-9 {
                    prop_assert!(!scored, "ray {angle:.3} rad from the normal is scored");
                }
            }
        }

        /// Sectors cover the circle: every direction has one, the same for any length.
        #[test]
        fn sectors_cover_the_circle(a in -100.0f64..100.0, length in 1e-6f64..1e6) {
            let (x, y) = direction(a);
            let s = sector(x * length, y * length);
            prop_assert!(s < SECTORS);
            let expected = ((a.rem_euclid(TAU)) / TAU * SECTORS as f64).floor() as usize % SECTORS;
            // At a sector's edge rounding may tell either.
            let edge = (a.rem_euclid(TAU) / TAU * SECTORS as f64).fract();
            if edge > 1e-6 && edge < 1.0 - 1e-6 {
                prop_assert_eq!(s, expected);
            }
        }
    }

    #[test]
    fn a_cell_no_shadow_restricts_is_scored_by_every_ray() {
        for s in 0..SECTORS {
            let a = (s as f64 + 0.5) / SECTORS as f64 * TAU;
            assert!(Ray::new(a.cos(), a.sin()).scores(0));
        }
    }

    #[test]
    fn a_cell_behind_two_faces_is_scored_through_either() {
        // Behind a corner's two faces: normals +x and +y.
        let faces = face_bit(1.0, 0.0) | face_bit(0.0, 1.0);
        assert!(Ray::new(1.0, -0.2).scores(faces));
        assert!(Ray::new(-0.2, 1.0).scores(faces));
        assert!(!Ray::new(-1.0, -1.0).scores(faces));
    }

    #[test]
    fn sectors_of_nothing_and_of_not_a_number_are_sectors() {
        assert!(sector(0.0, 0.0) < SECTORS);
        assert!(sector(f64::NAN, 1.0) < SECTORS);
        assert!(sector(f64::INFINITY, f64::NEG_INFINITY) < SECTORS);
    }
}
