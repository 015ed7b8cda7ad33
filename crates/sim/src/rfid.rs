//! The RFID reader's view of the tags: an M5e with one forward-facing patch antenna.
//!
//! A passive UHF tag answers when the reader's carrier reaches it with enough power to wake
//! its chip (the forward link); the reader then hears its backscatter (the reverse link).
//! Both links lose power with distance (log-distance path loss), off the antenna's boresight
//! (a patch's beam), off the tag's face (a tag on a wall is read poorly from behind), and
//! through walls; log-normal fading varies each read cycle and each tag has a fixed offset
//! of its own. The forward link limits the range, as measured for passive tags by Hähnel et
//! al. (2004, detections to about 5–6 m in the main direction, falling off sideways) and Joho,
//! Plagemann and Burgard (2009, RSSI falling with distance and bearing, with large spread).
//!
//! Per read cycle (every ~50 ms) each tag within `max_range_m` gets `rounds_per_cycle`
//! inventory rounds; a round succeeds with probability
//! `Φ((P_fwd − tag_sensitivity) / spread) · Φ((P_rev − reader_sensitivity) / spread)` where
//! Φ is the standard normal distribution function (the chips' sensitivities vary). The tag is reported when at least one round succeeds, with its
//! read count and the reverse-link power as RSSI (dBm).

use rand::Rng;
use rand_distr::{Distribution, Normal};
use rfidbot_msgs::{Pose2, TagRead};

use crate::world::Tag;

/// The model's parameters; the defaults describe an M5e at 30 dBm with a 6 dBi patch and
/// ordinary Gen2 wall tags.
#[derive(Clone, Debug, PartialEq)]
pub struct RfidConfig {
    /// Conducted transmit power, dBm (the M5e's read power 3000 cdBm).
    pub tx_power_dbm: f64,
    /// Cable and connector loss, dB (each way).
    pub cable_loss_db: f64,
    /// Antenna gain on boresight, dBi.
    pub antenna_gain_dbi: f64,
    /// Antenna half-power beam width, degrees.
    pub antenna_beamwidth_deg: f64,
    /// Most the antenna pattern attenuates off-axis, dB.
    pub antenna_back_loss_db: f64,
    /// Antenna pose on the robot (x ahead, y left, metres; theta its boresight).
    pub antenna_mount: Pose2,
    /// Antenna height above the floor, metres.
    pub antenna_height_m: f64,
    /// Tag antenna gain towards its face, dBi.
    pub tag_gain_dbi: f64,
    /// Tag half-power beam width about its face's normal, degrees.
    pub tag_beamwidth_deg: f64,
    /// Most the tag pattern attenuates (seen edge-on or from behind), dB.
    pub tag_back_loss_db: f64,
    /// Forward power a tag needs to answer, dBm.
    pub tag_sensitivity_dbm: f64,
    /// Backscatter power the reader needs, dBm.
    pub reader_sensitivity_dbm: f64,
    /// Backscatter modulation loss, dB.
    pub backscatter_loss_db: f64,
    /// Path-loss exponent (2 in free space; more indoors).
    pub path_loss_exponent: f64,
    /// Carrier frequency for the path-loss reference, MHz.
    pub frequency_mhz: f64,
    /// Log-normal fading per read cycle and tag, dB (standard deviation).
    pub fading_sigma_db: f64,
    /// Fixed per-tag offset (tag-to-tag variation), dB (standard deviation).
    pub tag_offset_sigma_db: f64,
    /// Noise on the reported RSSI, dB (standard deviation).
    pub rssi_noise_db: f64,
    /// Spread of the detection threshold (standard deviation), dB.
    pub threshold_slope_db: f64,
    /// Loss through a wall, dB.
    pub wall_loss_db: f64,
    /// Loss through glass, dB.
    pub glass_loss_db: f64,
    /// Loss through a closed door, dB.
    pub door_loss_db: f64,
    /// Loss through a box, dB.
    pub box_loss_db: f64,
    /// Inventory rounds per read cycle.
    pub rounds_per_cycle: u32,
    /// Read cycle period, seconds (Read Tag Multiple timeout plus overhead).
    pub cycle_s: f64,
    /// Tags farther than this are not considered at all, metres.
    pub max_range_m: f64,
}

impl Default for RfidConfig {
    fn default() -> Self {
        RfidConfig {
            tx_power_dbm: 30.0,
            cable_loss_db: 1.0,
            antenna_gain_dbi: 6.0,
            antenna_beamwidth_deg: 70.0,
            antenna_back_loss_db: 25.0,
            antenna_mount: Pose2::new(0.05, 0.0, 0.0),
            antenna_height_m: 0.35,
            tag_gain_dbi: 2.0,
            tag_beamwidth_deg: 120.0,
            tag_back_loss_db: 20.0,
            tag_sensitivity_dbm: -10.0,
            reader_sensitivity_dbm: -75.0,
            backscatter_loss_db: 6.0,
            path_loss_exponent: 2.8,
            frequency_mhz: 915.0,
            fading_sigma_db: 2.5,
            tag_offset_sigma_db: 1.5,
            rssi_noise_db: 1.0,
            threshold_slope_db: 1.0,
            wall_loss_db: 8.0,
            glass_loss_db: 3.0,
            door_loss_db: 4.0,
            box_loss_db: 6.0,
            rounds_per_cycle: 4,
            cycle_s: 0.05,
            max_range_m: 8.0,
        }
    }
}

/// What lies between the antenna and a tag.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Attenuation {
    /// Walls crossed.
    pub walls: u32,
    /// Glass panes crossed.
    pub glass: u32,
    /// Closed doors crossed.
    pub doors: u32,
    /// Boxes crossed.
    pub boxes: u32,
}

/// The geometry of one antenna–tag link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// 3-D distance, metres.
    pub distance: f64,
    /// Angle off the antenna's boresight, radians.
    pub off_boresight: f64,
    /// Angle between the tag's face normal and the direction to the antenna, radians.
    pub off_tag_face: f64,
    /// What lies between.
    pub attenuation: Attenuation,
}

impl Link {
    /// The link from an antenna at `antenna` (world pose, at `antenna_height`) to a tag.
    pub fn new(antenna: Pose2, antenna_height: f64, tag: &Tag, attenuation: Attenuation) -> Link {
        let (dx, dy, dz) = (tag.x - antenna.x, tag.y - antenna.y, tag.height - antenna_height);
        let distance = (dx * dx + dy * dy + dz * dz).sqrt().max(0.05);
        let (s, c) = antenna.theta.sin_cos();
        let off_boresight = ((dx * c + dy * s) / distance).clamp(-1.0, 1.0).acos();
        let horizontal = (dx * dx + dy * dy).sqrt().max(1e-9);
        let (fs, fc) = tag.facing.sin_cos();
        let off_tag_face = ((-dx * fc - dy * fs) / horizontal).clamp(-1.0, 1.0).acos();
        Link { distance, off_boresight, off_tag_face, attenuation }
    }
}

fn pattern_db(off_axis: f64, beamwidth_deg: f64, floor_db: f64) -> f64 {
    let ratio = off_axis.to_degrees() / beamwidth_deg;
    -(12.0 * ratio * ratio).min(floor_db)
}

/// The standard normal distribution function (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7).
fn normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736 + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-z * z).exp();
    if x >= 0.0 { 0.5 * (1.0 + erf) } else { 0.5 * (1.0 - erf) }
}

impl RfidConfig {
    /// Free-space path loss at 1 m, dB.
    pub fn reference_loss_db(&self) -> f64 {
        let wavelength = 299.792_458 / self.frequency_mhz;
        20.0 * (4.0 * std::f64::consts::PI / wavelength).log10()
    }

    /// One-way loss of a link except fading: path, patterns and what lies between, dB.
    fn one_way_gain_db(&self, link: &Link) -> f64 {
        let a = link.attenuation;
        let walls = f64::from(a.walls) * self.wall_loss_db
            + f64::from(a.glass) * self.glass_loss_db
            + f64::from(a.doors) * self.door_loss_db
            + f64::from(a.boxes) * self.box_loss_db;
        let path = self.reference_loss_db() + 10.0 * self.path_loss_exponent * link.distance.log10();
        self.antenna_gain_dbi
            + pattern_db(link.off_boresight, self.antenna_beamwidth_deg, self.antenna_back_loss_db)
            + self.tag_gain_dbi
            + pattern_db(link.off_tag_face, self.tag_beamwidth_deg, self.tag_back_loss_db)
            - path
            - walls
            - self.cable_loss_db
    }

    /// Forward power at the tag with a fading of `fade_db`, dBm.
    pub fn forward_dbm(&self, link: &Link, fade_db: f64) -> f64 {
        self.tx_power_dbm + self.one_way_gain_db(link) + fade_db
    }

    /// Backscatter power at the reader, dBm.
    pub fn reverse_dbm(&self, link: &Link, fade_db: f64) -> f64 {
        self.forward_dbm(link, fade_db) + self.one_way_gain_db(link) + fade_db - self.backscatter_loss_db
    }

    /// Probability that one inventory round reads the tag, given the fading.
    pub fn round_probability(&self, link: &Link, fade_db: f64) -> f64 {
        let fwd = self.forward_dbm(link, fade_db);
        let rev = self.reverse_dbm(link, fade_db);
        normal_cdf((fwd - self.tag_sensitivity_dbm) / self.threshold_slope_db)
            * normal_cdf((rev - self.reader_sensitivity_dbm) / self.threshold_slope_db)
    }

    /// Probability that a read cycle reports the tag: the expectation over the fading of
    /// `1 − (1 − p)^rounds` (for a tag with no offset of its own).
    pub fn detection_probability(&self, link: &Link) -> f64 {
        // Gauss–Hermite would do; a fine midpoint rule over ±5σ is plenty and obvious.
        let n = 400;
        let sigma = self.fading_sigma_db.max(1e-9);
        let mut total = 0.0;
        let mut weight = 0.0;
        for i in 0..n {
            let z = -5.0 + 10.0 * (i as f64 + 0.5) / n as f64;
            let w = (-0.5 * z * z).exp();
            let p = self.round_probability(link, z * sigma);
            total += w * (1.0 - (1.0 - p).powi(self.rounds_per_cycle as i32));
            weight += w;
        }
        total / weight
    }

    /// The range on boresight, face-on, with nothing between, at which the forward link is
    /// exactly at the tag's sensitivity (half the rounds succeed without fading), metres.
    pub fn threshold_range_m(&self, height_difference: f64) -> f64 {
        let budget = self.tx_power_dbm - self.cable_loss_db + self.antenna_gain_dbi + self.tag_gain_dbi
            - self.reference_loss_db()
            - self.tag_sensitivity_dbm;
        let d3 = 10f64.powf(budget / (10.0 * self.path_loss_exponent));
        (d3 * d3 - height_difference * height_difference).max(0.0).sqrt()
    }

    /// Draws one read cycle of one tag: `None` when it is not read, else its read count and
    /// RSSI. `offset_db` is the tag's fixed offset.
    pub fn read(&self, link: &Link, offset_db: f64, rng: &mut impl Rng) -> Option<(u16, i16)> {
        let fade = Normal::new(0.0, self.fading_sigma_db.max(0.0)).map_or(0.0, |n| n.sample(rng)) + offset_db;
        let p = self.round_probability(link, fade);
        let count = (0..self.rounds_per_cycle).filter(|_| rng.random::<f64>() < p).count() as u16;
        if count == 0 {
            return None;
        }
        let noise = Normal::new(0.0, self.rssi_noise_db.max(0.0)).map_or(0.0, |n| n.sample(rng));
        let rssi = (self.reverse_dbm(link, fade) + noise).round().clamp(-128.0, 0.0) as i16;
        Some((count, rssi))
    }
}

/// A tag read, as the simulator reports it.
pub(crate) fn tag_read(tag: &Tag, count: u16, rssi: i16, frequency_khz: u32) -> TagRead {
    TagRead {
        epc: tag.epc.clone(),
        rssi_dbm: rssi,
        antenna: 1,
        frequency_khz: Some(frequency_khz),
        read_count: count,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn link(distance: f64) -> Link {
        Link { distance, off_boresight: 0.0, off_tag_face: 0.0, attenuation: Attenuation::default() }
    }

    #[test]
    fn normal_cdf_is_accurate() {
        for (x, want) in [(0.0, 0.5), (1.0, 0.841_344_746), (-1.96, 0.024_997_895), (3.0, 0.998_650_102)] {
            assert!((normal_cdf(x) - want).abs() < 2e-7, "{x}");
        }
    }

    #[test]
    fn geometry_of_a_link() {
        let tag = Tag {
            epc: "aa".parse().unwrap(),
            x: 2.0,
            y: 1.0,
            height: 0.35,
            facing: -std::f64::consts::FRAC_PI_2,
        };
        let l = Link::new(Pose2::new(0.0, 0.0, 0.0), 0.35, &tag, Attenuation::default());
        assert!((l.distance - 5f64.sqrt()).abs() < 1e-12);
        assert!((l.off_boresight - (1.0f64 / 2.0).atan()).abs() < 1e-12);
        // The tag faces -y; the reader is at -x, -y from it.
        assert!((l.off_tag_face - (2.0f64 / 1.0).atan()).abs() < 1e-12);
    }

    #[test]
    fn detection_falls_with_range_and_is_half_near_the_threshold_range() {
        let cfg = RfidConfig { fading_sigma_db: 0.0, ..RfidConfig::default() };
        let d50 = cfg.threshold_range_m(0.0);
        assert!((3.0..5.0).contains(&d50), "{d50}");
        let p = |d: f64| cfg.round_probability(&link(d), 0.0);
        assert!((p(d50) - 0.5).abs() < 0.01, "{}", p(d50));
        assert!(p(1.0) > 0.999 && p(2.0 * d50) < 0.001);
        let cfg = RfidConfig::default();
        let mut last = 1.0;
        for d in [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0] {
            let q = cfg.detection_probability(&link(d));
            assert!(q <= last + 1e-12, "not monotone at {d}");
            last = q;
        }
        assert!(cfg.detection_probability(&link(1.0)) > 0.99);
        assert!(cfg.detection_probability(&link(2.0 * d50)) < 0.01);
        assert!(cfg.detection_probability(&link(cfg.max_range_m)) < 0.001);
    }

    #[test]
    fn sampled_detection_rate_matches_the_model() {
        let cfg = RfidConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for d in [1.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0] {
            let n = 20_000;
            let hits = (0..n).filter(|_| cfg.read(&link(d), 0.0, &mut rng).is_some()).count();
            let rate = hits as f64 / n as f64;
            let expected = cfg.detection_probability(&link(d));
            // Binomial standard error is at most 0.0036 for n = 20 000; allow 4 of them.
            assert!((rate - expected).abs() < 0.015, "at {d} m: sampled {rate}, model {expected}");
        }
    }

    #[test]
    fn walls_and_angles_cost_signal() {
        let cfg = RfidConfig::default();
        let open = cfg.forward_dbm(&link(2.0), 0.0);
        let mut walled = link(2.0);
        walled.attenuation.walls = 1;
        assert!((open - cfg.forward_dbm(&walled, 0.0) - cfg.wall_loss_db).abs() < 1e-9);
        let mut sideways = link(2.0);
        sideways.off_boresight = (cfg.antenna_beamwidth_deg / 2.0).to_radians();
        assert!((open - cfg.forward_dbm(&sideways, 0.0) - 3.0).abs() < 1e-9);
        let mut behind = link(2.0);
        behind.off_tag_face = std::f64::consts::PI;
        assert!((open - cfg.forward_dbm(&behind, 0.0) - cfg.tag_back_loss_db).abs() < 1e-9);
        // RSSI at 1 m is strong; near the threshold range it is far weaker.
        let near = cfg.reverse_dbm(&link(1.0), 0.0);
        let far = cfg.reverse_dbm(&link(cfg.threshold_range_m(0.0)), 0.0);
        assert!(near > -35.0 && far < -50.0 && far > cfg.reader_sensitivity_dbm, "{near} {far}");
    }
}
#[cfg(test)]
mod curve_print {
    #[test]
    #[ignore = "prints the detection curve for docs/SIMULATOR.md"]
    fn print_detection_curve() {
        let cfg = super::RfidConfig::default();
        println!("threshold range {:.2} m", cfg.threshold_range_m(0.65));
        for d in [0.5, 1.0, 2.0, 3.0, 3.5, 4.0, 5.0, 6.0, 7.0, 8.0] {
            let l = super::Link {
                distance: d,
                off_boresight: 0.0,
                off_tag_face: 0.0,
                attenuation: Default::default(),
            };
            let side = super::Link { off_boresight: 45f64.to_radians(), ..l };
            let wall =
                super::Link { attenuation: super::Attenuation { walls: 1, ..Default::default() }, ..l };
            println!(
                "| {d} | {:.3} | {:.3} | {:.3} | {:.1} |",
                cfg.detection_probability(&l),
                cfg.detection_probability(&side),
                cfg.detection_probability(&wall),
                cfg.reverse_dbm(&l, 0.0)
            );
        }
    }
}
