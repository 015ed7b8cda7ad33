//! The scanner's parameters (from PP), and its scans as laser messages.

use rfidbot_msgs::LaserScan;

use crate::reply::ReplyError;

/// What PP says about a scanner: nothing model-specific is hard-coded elsewhere.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Params {
    /// Model name.
    pub model: String,
    /// Shortest valid range, mm (smaller values are error codes).
    pub dmin: u32,
    /// Longest valid range, mm.
    pub dmax: u32,
    /// Steps per full turn.
    pub ares: u32,
    /// First measurable step.
    pub amin: u32,
    /// Last measurable step.
    pub amax: u32,
    /// The step straight ahead.
    pub afrt: u32,
    /// Rotation speed, rpm.
    pub scan_rpm: u32,
}

impl Params {
    /// The URG-04LX's parameters.
    pub fn urg_04lx() -> Params {
        Params {
            model: "URG-04LX".into(),
            dmin: 20,
            dmax: 5600,
            ares: 1024,
            amin: 44,
            amax: 725,
            afrt: 384,
            scan_rpm: 600,
        }
    }

    /// The UTM-30LX's parameters.
    pub fn utm_30lx() -> Params {
        Params {
            model: "UTM-30LX".into(),
            dmin: 23,
            dmax: 60000,
            ares: 1440,
            amin: 0,
            amax: 1080,
            afrt: 540,
            scan_rpm: 2400,
        }
    }

    /// From PP's `KEY:VALUE` lines.
    pub fn from_info(info: &[(String, String)]) -> Result<Params, ReplyError> {
        let get = |k: &str| -> Result<u32, ReplyError> {
            let v = info.iter().find(|(key, _)| key == k).map(|(_, v)| v).ok_or_else(|| {
                ReplyError::Malformed { echo: "PP".into(), message: format!("no {k} line") }
            })?;
            v.trim().parse().map_err(|_| ReplyError::Malformed {
                echo: "PP".into(),
                message: format!("{k}:{v} is not a number"),
            })
        };
        let p = Params {
            model: info.iter().find(|(k, _)| k == "MODL").map(|(_, v)| v.clone()).unwrap_or_default(),
            dmin: get("DMIN")?,
            dmax: get("DMAX")?,
            ares: get("ARES")?,
            amin: get("AMIN")?,
            amax: get("AMAX")?,
            afrt: get("AFRT")?,
            scan_rpm: get("SCAN")?,
        };
        if p.ares == 0 || p.amin > p.amax || p.scan_rpm == 0 || p.dmin >= p.dmax {
            return Err(ReplyError::Malformed {
                echo: "PP".into(),
                message: format!("inconsistent parameters {p:?}"),
            });
        }
        Ok(p)
    }

    /// The PP lines of these parameters (`KEY:VALUE`, no sums).
    pub fn info_lines(&self) -> Vec<String> {
        vec![
            format!("MODL:{}", self.model),
            format!("DMIN:{}", self.dmin),
            format!("DMAX:{}", self.dmax),
            format!("ARES:{}", self.ares),
            format!("AMIN:{}", self.amin),
            format!("AMAX:{}", self.amax),
            format!("AFRT:{}", self.afrt),
            format!("SCAN:{}", self.scan_rpm),
        ]
    }

    /// Angle of a step, radians, counter-clockwise from straight ahead.
    pub fn angle(&self, step: u32) -> f64 {
        (f64::from(step) - f64::from(self.afrt)) * std::f64::consts::TAU / f64::from(self.ares)
    }

    /// Seconds per scan.
    pub fn period_s(&self) -> f64 {
        60.0 / f64::from(self.scan_rpm)
    }

    /// The laser message of a scan's values (mm) from step `first`, `cluster` steps a value.
    /// Error codes (< DMIN) stay below `range_min`: invalid readings, not distances.
    pub fn message(&self, first: u32, cluster: u32, values: &[u32]) -> LaserScan {
        let cluster = cluster.max(1);
        let inc = std::f64::consts::TAU / f64::from(self.ares) * f64::from(cluster);
        // A cluster's value stands at its middle step.
        let angle_min = self.angle(first)
            + (f64::from(cluster) - 1.0) / 2.0 * std::f64::consts::TAU / f64::from(self.ares);
        LaserScan {
            angle_min,
            angle_increment: inc,
            range_min: self.dmin as f32 / 1000.0,
            range_max: self.dmax as f32 / 1000.0,
            ranges: values.iter().map(|&v| v as f32 / 1000.0).collect(),
            intensities: None,
            odom: None,
            pose: None,
        }
    }
}

/// How a one-degree bin takes its value from the 2–3 steps in it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinChoice {
    /// The step nearest the bin's centre angle.
    Nearest,
    /// The smallest valid reading among the steps in `[θ − ½°, θ + ½°)`; invalid when none
    /// is valid. The conservative choice: a thin obstacle is never lost between steps.
    MinValid,
}

/// Downsamples a scan to `bins` one-degree bins centred from `first_deg` up (181 bins from
/// −90° give the report's SICK-like −90…+90° scan). A bin with no reading in the scan is
/// invalid (0).
pub fn downsample(scan: &LaserScan, first_deg: f64, bins: usize, choice: BinChoice) -> LaserScan {
    let n = scan.ranges.len();
    let index_of = |angle: f64| (angle - scan.angle_min) / scan.angle_increment;
    let mut ranges = Vec::with_capacity(bins);
    for b in 0..bins {
        let centre = (first_deg + b as f64).to_radians();
        let value = match choice {
            BinChoice::Nearest => {
                let i = index_of(centre).round();
                if i >= 0.0 && (i as usize) < n { scan.ranges[i as usize] } else { 0.0 }
            }
            BinChoice::MinValid => {
                let lo = index_of(centre - 0.5f64.to_radians()).ceil().max(0.0) as usize;
                let hi = index_of(centre + 0.5f64.to_radians()).ceil().max(0.0) as usize;
                (lo..hi.min(n))
                    .map(|i| scan.ranges[i])
                    .filter(|r| scan.is_valid(*r))
                    .min_by(f32::total_cmp)
                    .unwrap_or(0.0)
            }
        };
        ranges.push(value);
    }
    LaserScan {
        angle_min: first_deg.to_radians(),
        angle_increment: 1f64.to_radians(),
        ranges,
        intensities: None,
        ..scan.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urg_04lx_steps_and_bins() {
        let p = Params::urg_04lx();
        assert!((p.angle(44).to_degrees() + 119.53125).abs() < 1e-9);
        assert!((p.angle(725).to_degrees() - 119.8828125).abs() < 1e-9);
        // 682 readings of 1000 mm except step 128 (−90°) = 500 and step 129 = 10 (an error).
        let mut values = vec![1000u32; 682];
        values[128 - 44] = 500;
        values[129 - 44] = 10;
        let scan = p.message(44, 1, &values);
        assert_eq!(scan.ranges.len(), 682);
        assert!(!scan.is_valid(scan.ranges[129 - 44]));
        let nearest = downsample(&scan, -90.0, 181, BinChoice::Nearest);
        assert_eq!(nearest.ranges.len(), 181);
        assert_eq!(nearest.ranges[0], 0.5, "−90° is step 128");
        assert_eq!(nearest.ranges[90], 1.0);
        let min = downsample(&scan, -90.0, 181, BinChoice::MinValid);
        assert_eq!(min.ranges[0], 0.5);
        assert!((nearest.angle_min + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn min_valid_skips_error_codes_and_keeps_thin_obstacles() {
        let p = Params::urg_04lx();
        let mut values = vec![3000u32; 682];
        // Step 385 (+0.35°) sees a pole at 800 mm; step 384 (0°) has an error code.
        values[385 - 44] = 800;
        values[384 - 44] = 7;
        let scan = p.message(44, 1, &values);
        let min = downsample(&scan, -90.0, 181, BinChoice::MinValid);
        assert_eq!(min.ranges[90], 0.8);
        let nearest = downsample(&scan, -90.0, 181, BinChoice::Nearest);
        assert!(!nearest.is_valid(nearest.ranges[90]));
    }

    #[test]
    fn parses_pp() {
        let info: Vec<(String, String)> = Params::urg_04lx()
            .info_lines()
            .iter()
            .map(|l| l.split_once(':').unwrap())
            .map(|(a, b)| (a.into(), b.into()))
            .collect();
        assert_eq!(Params::from_info(&info).unwrap(), Params::urg_04lx());
        assert!(Params::from_info(&info[..3]).is_err());
    }
}
