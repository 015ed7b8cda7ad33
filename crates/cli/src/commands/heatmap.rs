use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use image::{Rgb, RgbImage};
use rfidbot_heatmap::{Estimate, EstimateOptions, Heatmap, Trajectory, cycles, estimate, tags_in_order};
use rfidbot_msgs::{Message, Pose2, Record, Time, topics};
use rfidbot_slam::eval;

use crate::input::{ReadArgs, poses_on, read_topics, stamped};

/// Per-tag RFID heatmaps and tag positions from a run's reads and the robot's path.
///
/// Each read cycle is placed where the antenna was (the robot's pose at that time, from
/// --trajectory or the log's own poses, composed with the antenna's mount). For every tag it
/// writes DIR/heatmap-<EPC>.png (mean RSSI where it was read, dark where it was missed, its
/// estimated position as a black cross and, for a simulated run, its true place as a green
/// ring) and DIR/tags.csv: the position that best explains the tag's reads and misses. When
/// the log holds the simulator's ground truth, the errors are printed.
///
/// Examples:
///   rfidbot heatmap run.mcap -o heatmaps/
///   rfidbot heatmap run.mcap --trajectory map/trajectory.tum -o map/
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct HeatmapArgs {
    /// The log with /rfid/reads
    log: PathBuf,
    /// The folder to write into (created if missing)
    #[arg(short, long, value_name = "DIR")]
    output: PathBuf,
    /// The robot's poses (TUM, e.g. `rfidbot map`'s trajectory.tum); default: the log's own
    /// (/localization/pose, /ground_truth/pose, /odom, the first present)
    #[arg(long, value_name = "TUM")]
    trajectory: Option<PathBuf>,
    /// A map (map_server YAML, e.g. `rfidbot map`'s DIR/map.yaml) drawn under the heatmaps; it
    /// must be in the frame of the poses (give `rfidbot map`'s trajectory.tum with its map)
    #[arg(long, value_name = "YAML")]
    map: Option<PathBuf>,
    /// Heatmap cell size, metres
    #[arg(long, default_value_t = 0.25)]
    resolution: f64,
    /// The antenna's distance ahead of the robot's centre, metres
    #[arg(long, default_value_t = 0.05, allow_negative_numbers = true)]
    antenna_x: f64,
    /// The antenna's boresight off the robot's heading, degrees (counter-clockwise)
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    antenna_yaw_deg: f64,
    #[command(flatten)]
    read: ReadArgs,
}

const PIXELS_PER_CELL: u32 = 4;

impl HeatmapArgs {
    pub fn run(self) -> Result<()> {
        if !(self.resolution >= 0.02 && self.resolution <= 5.0) {
            bail!("--resolution must be between 0.02 and 5 m");
        }
        // What a heatmap needs; a run's camera frames and robot state are passed over unread.
        let wanted = &[
            topics::RFID_READS,
            topics::LOCALIZATION_POSE,
            topics::GROUND_TRUTH_POSE,
            topics::GROUND_TRUTH_TAGS,
            topics::ODOM,
            topics::SCAN,
        ];
        let (log, _) = read_topics(&self.log, &self.read, wanted)?;
        let mut records = log.records;
        records.sort_by_key(|r| r.time);
        let (poses, source) = match &self.trajectory {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read {}", path.display()))?;
                let est = eval::parse_tum(&path.display().to_string(), &text).map_err(anyhow::Error::msg)?;
                let poses =
                    est.iter().map(|s| (Time::from_secs_f64(s.0), Pose2::new(s.1, s.2, s.3))).collect();
                (poses, path.display().to_string())
            }
            None => {
                let Some(topic) = rfidbot_logs::default_pose_topic(&records) else {
                    bail!("{} has no poses; give the robot's path with --trajectory", self.log.display());
                };
                (poses_on(&records, topic), topic.to_string())
            }
        };
        // Between two scans of a slow log (1–3 s) the pose is interpolated; a longer gap is a
        // hole in the path.
        let trajectory = Trajectory::new(poses, 3.5);
        let mount = Pose2::new(self.antenna_x, 0.0, self.antenna_yaw_deg.to_radians());
        let (cycles, unplaced) = cycles(&records, &trajectory, mount);
        if cycles.is_empty() {
            bail!("{} has no /rfid/reads within the robot's path ({source})", self.log.display());
        }
        let tags = tags_in_order(&cycles);
        let started = Instant::now();
        let options = EstimateOptions::default();
        let estimates: Vec<Option<Estimate>> = tags.iter().map(|t| estimate(&cycles, t, &options)).collect();
        let elapsed = started.elapsed().as_secs_f64();
        let truth = Truth::of(&records, &trajectory);

        std::fs::create_dir_all(&self.output)
            .with_context(|| format!("cannot create {}", self.output.display()))?;
        let map = match &self.map {
            Some(path) => Some(rfidbot_gridmap::OccupancyMap::load(path)?),
            None => None,
        };
        let extent = map.as_ref().map(|m| {
            let g = m.geometry;
            let (w, h) = g.extent();
            [g.origin_x, g.origin_y, g.origin_x + w, g.origin_y + h]
        });
        let geometry = Heatmap::geometry_for(&cycles, self.resolution, 3.0, extent);
        let mut csv = String::from("epc,x,y,detections,cycles,range_m,spread_m,true_x,true_y,error_m\n");
        let mut errors = Vec::new();
        for (tag, est) in tags.iter().zip(&estimates) {
            let heatmap = Heatmap::build(&cycles, tag, geometry);
            let true_at = truth.as_ref().and_then(|t| t.position(tag));
            let png = self.output.join(format!("heatmap-{tag}.png"));
            render(&heatmap, map.as_ref(), est.as_ref(), true_at)
                .save(&png)
                .with_context(|| format!("cannot write {}", png.display()))?;
            let Some(e) = est else {
                csv.push_str(&format!("{tag},,,,,,,,,\n"));
                continue;
            };
            let (tx, ty, err) = match true_at {
                Some((x, y)) => {
                    let d = (e.x - x).hypot(e.y - y);
                    errors.push(d);
                    (format!("{x:.3}"), format!("{y:.3}"), format!("{d:.3}"))
                }
                None => Default::default(),
            };
            csv.push_str(&format!(
                "{tag},{:.3},{:.3},{},{},{},{:.3},{tx},{ty},{err}\n",
                e.x, e.y, e.detections, e.cycles, e.range_m, e.spread_m
            ));
        }
        let csv_path = self.output.join("tags.csv");
        std::fs::write(&csv_path, csv).with_context(|| format!("cannot write {}", csv_path.display()))?;
        let located = estimates.iter().flatten().count();
        println!(
            "{} read cycles placed on the path from {source} ({unplaced} outside it); {} tags read, {located} located in {elapsed:.2} s",
            cycles.len(),
            tags.len()
        );
        if let Some(t) = &truth {
            if errors.is_empty() {
                println!("no located tag is in the ground truth");
            } else {
                errors.sort_by(f64::total_cmp);
                let mean = errors.iter().sum::<f64>() / errors.len() as f64;
                println!(
                    "tag position error against ground truth{}: mean {mean:.3} m, median {:.3} m, max {:.3} m over {} tags ({} tags in the world)",
                    if t.aligned { " (path aligned onto the true path)" } else { "" },
                    errors[errors.len() / 2],
                    errors[errors.len() - 1],
                    errors.len(),
                    t.tags.len()
                );
            }
        }
        println!("wrote tags.csv and {} heatmaps to {}", tags.len(), self.output.display());
        Ok(())
    }
}

/// The simulator's tags, in the frame of the path the cycles were placed on.
struct Truth {
    tags: Vec<(String, f64, f64)>,
    /// Whether the path was not the true one and was aligned onto it.
    aligned: bool,
}

impl Truth {
    fn of(records: &[Record], path: &Trajectory) -> Option<Truth> {
        let tags = records.iter().find_map(|r| match &r.message {
            Message::GroundTruthTags(t) if r.topic == topics::GROUND_TRUTH_TAGS => Some(t.tags.clone()),
            _ => None,
        })?;
        let true_path = stamped(&poses_on(records, topics::GROUND_TRUTH_POSE));
        let est = stamped(path.poses());
        // The true place of each tag in the path's frame: the path laid onto the true one,
        // the inverse of that applied to the tags.
        // Without poses at common times the two frames cannot be related: no comparison.
        let to_world = eval::rigid_alignment(&true_path, &est, 0.02)?;
        let aligned = to_world.x.hypot(to_world.y) + to_world.theta.abs() > 1e-9;
        let to_path = to_world.inverse();
        let tags = tags
            .iter()
            .map(|t| {
                let p = to_path.compose(&Pose2::new(t.x, t.y, 0.0));
                (t.epc.to_string(), p.x, p.y)
            })
            .collect();
        Some(Truth { tags, aligned })
    }

    fn position(&self, epc: &rfidbot_msgs::Epc) -> Option<(f64, f64)> {
        self.tags.iter().find(|t| t.0 == epc.as_str()).map(|t| (t.1, t.2))
    }
}

/// Mean RSSI from blue (weakest) to red (strongest); dark grey where cycles missed the tag;
/// under them the map (walls black, free space white) or, without one, light grey.
fn render(
    h: &Heatmap,
    map: Option<&rfidbot_gridmap::OccupancyMap>,
    est: Option<&Estimate>,
    truth: Option<(f64, f64)>,
) -> RgbImage {
    let g = h.geometry;
    let (w, ht) = (g.width as u32 * PIXELS_PER_CELL, g.height as u32 * PIXELS_PER_CELL);
    let mut img = RgbImage::from_pixel(w, ht, Rgb([236, 236, 236]));
    if let Some(map) = map {
        let px = g.resolution / f64::from(PIXELS_PER_CELL);
        for (x, y, p) in img.enumerate_pixels_mut() {
            let wx = g.origin_x + (f64::from(x) + 0.5) * px;
            let wy = g.origin_y + (f64::from(ht - 1 - y) + 0.5) * px;
            *p = match map.cell_at(wx, wy) {
                rfidbot_gridmap::Cell::Occupied => Rgb([30, 30, 30]),
                rfidbot_gridmap::Cell::Free => Rgb([255, 255, 255]),
                rfidbot_gridmap::Cell::Unknown => Rgb([205, 205, 205]),
            };
        }
    }
    let (lo, hi) = h.rssi_range().unwrap_or((0.0, 1.0));
    for row in 0..g.height {
        for col in 0..g.width {
            let c = h.cell(col, row);
            let colour = match (c.mean_rssi(), c.cycles) {
                (Some(rssi), _) => ramp(if hi > lo { (rssi - lo) / (hi - lo) } else { 1.0 }),
                (None, n) if n > 0 => Rgb([110, 110, 110]),
                _ => continue,
            };
            let top = (g.height - 1 - row) as u32 * PIXELS_PER_CELL;
            for dy in 0..PIXELS_PER_CELL {
                for dx in 0..PIXELS_PER_CELL {
                    img.put_pixel(col as u32 * PIXELS_PER_CELL + dx, top + dy, colour);
                }
            }
        }
    }
    let to_px = |x: f64, y: f64| -> (i64, i64) {
        let px = ((x - g.origin_x) / g.resolution * f64::from(PIXELS_PER_CELL)) as i64;
        let py = i64::from(ht) - 1 - ((y - g.origin_y) / g.resolution * f64::from(PIXELS_PER_CELL)) as i64;
        (px, py)
    };
    let mut put = |x: i64, y: i64, c: Rgb<u8>| {
        if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < ht {
            img.put_pixel(x as u32, y as u32, c);
        }
    };
    if let Some((x, y)) = truth {
        let (cx, cy) = to_px(x, y);
        for k in 0..64 {
            let a = f64::from(k) / 64.0 * std::f64::consts::TAU;
            put(cx + (7.0 * a.cos()) as i64, cy + (7.0 * a.sin()) as i64, Rgb([0, 160, 0]));
        }
    }
    if let Some(e) = est {
        let (cx, cy) = to_px(e.x, e.y);
        for d in -6..=6 {
            put(cx + d, cy + d, Rgb([0, 0, 0]));
            put(cx + d, cy - d, Rgb([0, 0, 0]));
        }
    }
    img
}

/// Blue → cyan → yellow → red for 0…1.
fn ramp(t: f64) -> Rgb<u8> {
    let t = t.clamp(0.0, 1.0);
    let stops = [
        (0.0, [40.0, 60.0, 200.0]),
        (0.35, [40.0, 200.0, 220.0]),
        (0.7, [240.0, 220.0, 40.0]),
        (1.0, [220.0, 30.0, 30.0]),
    ];
    let i = stops.iter().rposition(|s| s.0 <= t).unwrap_or(0).min(stops.len() - 2);
    let (a, b) = (stops[i], stops[i + 1]);
    let f = (t - a.0) / (b.0 - a.0);
    let mix = |k: usize| (a.1[k] + f * (b.1[k] - a.1[k])) as u8;
    Rgb([mix(0), mix(1), mix(2)])
}
