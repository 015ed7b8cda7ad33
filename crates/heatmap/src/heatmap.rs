//! Per-tag heatmaps over the antenna's positions: how often the tag answered from each cell
//! and how strongly.

use rfidbot_gridmap::GridGeometry;
use rfidbot_msgs::Epc;

use crate::cycles::Cycle;

/// What one cell saw of one tag.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CellStats {
    /// Read cycles with the antenna in this cell.
    pub cycles: u32,
    /// Of those, the cycles that read the tag.
    pub detections: u32,
    /// Sum of the RSSI of those reads, dBm.
    pub rssi_sum: f64,
}

impl CellStats {
    /// Detections per cycle, when the cell saw any cycle.
    pub fn detection_rate(&self) -> Option<f64> {
        (self.cycles > 0).then(|| f64::from(self.detections) / f64::from(self.cycles))
    }

    /// The mean RSSI of the reads, dBm, when there were any.
    pub fn mean_rssi(&self) -> Option<f64> {
        (self.detections > 0).then(|| self.rssi_sum / f64::from(self.detections))
    }
}

/// One tag's heatmap.
#[derive(Clone, Debug, PartialEq)]
pub struct Heatmap {
    /// The tag.
    pub epc: Epc,
    /// The grid (row 0 at the bottom, as map_server's).
    pub geometry: GridGeometry,
    cells: Vec<CellStats>,
}

impl Heatmap {
    /// The grid of cell size `resolution` (metres) covering every cycle's antenna position
    /// with `margin` metres around, and `also` (min x, min y, max x, max y: a map's extent,
    /// say) when given.
    pub fn geometry_for(
        cycles: &[Cycle],
        resolution: f64,
        margin: f64,
        also: Option<[f64; 4]>,
    ) -> GridGeometry {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for c in cycles {
            x0 = x0.min(c.antenna.x - margin);
            y0 = y0.min(c.antenna.y - margin);
            x1 = x1.max(c.antenna.x + margin);
            y1 = y1.max(c.antenna.y + margin);
        }
        if let Some([ax0, ay0, ax1, ay1]) = also {
            (x0, y0, x1, y1) = (x0.min(ax0), y0.min(ay0), x1.max(ax1), y1.max(ay1));
        }
        if x0 > x1 {
            (x0, y0, x1, y1) = (-margin, -margin, margin, margin);
        }
        let origin_x = (x0 / resolution).floor() * resolution;
        let origin_y = (y0 / resolution).floor() * resolution;
        GridGeometry {
            resolution,
            width: ((x1 - origin_x) / resolution).ceil() as usize + 1,
            height: ((y1 - origin_y) / resolution).ceil() as usize + 1,
            origin_x,
            origin_y,
        }
    }

    /// `epc`'s heatmap on `geometry`; cycles off the grid are left out.
    pub fn build(cycles: &[Cycle], epc: &Epc, geometry: GridGeometry) -> Heatmap {
        let mut cells = vec![CellStats::default(); geometry.len()];
        for c in cycles {
            let Some((col, row)) = geometry.cell_of(c.antenna.x, c.antenna.y) else { continue };
            let cell = &mut cells[geometry.index(col, row)];
            cell.cycles += 1;
            if let Some(rssi) = c.rssi(epc) {
                cell.detections += 1;
                cell.rssi_sum += rssi;
            }
        }
        Heatmap { epc: epc.clone(), geometry, cells }
    }

    /// The cell at column `col`, row `row`.
    pub fn cell(&self, col: usize, row: usize) -> CellStats {
        self.cells[self.geometry.index(col, row)]
    }

    /// The range of mean RSSI over the cells, dBm.
    pub fn rssi_range(&self) -> Option<(f64, f64)> {
        self.cells.iter().filter_map(CellStats::mean_rssi).fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
    }
}

/// The tags the cycles read, in the order first read.
pub fn tags_in_order(cycles: &[Cycle]) -> Vec<Epc> {
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for c in cycles {
        for (e, _) in &c.reads {
            if seen.insert(e.clone()) {
                out.push(e.clone());
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rfidbot_msgs::{Pose2, Time};

    #[test]
    fn counts_cycles_detections_and_rssi_per_cell() {
        let a: Epc = "aa".parse().unwrap();
        let b: Epc = "bb".parse().unwrap();
        let cycle = |x: f64, reads: Vec<(Epc, f64)>| Cycle {
            time: Time::default(),
            antenna: Pose2::new(x, 0.0, 0.0),
            reads,
        };
        let cycles = vec![
            cycle(0.1, vec![(b.clone(), -60.0)]),
            cycle(0.2, vec![(b.clone(), -50.0), (a.clone(), -70.0)]),
            cycle(0.3, vec![]),
            cycle(2.1, vec![(a.clone(), -40.0)]),
        ];
        assert_eq!(tags_in_order(&cycles), vec![b.clone(), a.clone()]);
        let g = Heatmap::geometry_for(&cycles, 1.0, 0.0, None);
        let wider = Heatmap::geometry_for(&cycles, 1.0, 0.0, Some([-5.0, -1.0, 1.0, 1.0]));
        assert!(wider.origin_x <= -5.0 && wider.width > g.width);
        let h = Heatmap::build(&cycles, &a, g);
        let first = h.cell(g.cell_of(0.1, 0.0).unwrap().0, 0);
        assert_eq!((first.cycles, first.detections), (3, 1));
        assert_eq!(first.mean_rssi(), Some(-70.0));
        assert!((first.detection_rate().unwrap() - 1.0 / 3.0).abs() < 1e-12);
        let far = h.cell(g.cell_of(2.1, 0.0).unwrap().0, 0);
        assert_eq!(far.detection_rate(), Some(1.0));
        assert_eq!(h.rssi_range(), Some((-70.0, -40.0)));
        let empty = h.cell(g.cell_of(1.5, 0.0).unwrap().0, 0);
        assert_eq!((empty.detection_rate(), empty.mean_rssi()), (None, None));
    }
}
