//! Occupancy maps and their map_server files.

use std::path::{Path, PathBuf};

use crate::{GridGeometry, MapYaml};

/// How the image's grey levels map to occupancy (map_server's `mode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapMode {
    /// Occupied, free or unknown.
    Trinary,
    /// Occupied, free, or a graded value in between.
    Scale,
    /// The grey value is the occupancy (0–100, 255 unknown).
    Raw,
}

/// What a cell is, by the map's thresholds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// Nothing there.
    Free,
    /// An obstacle.
    Occupied,
    /// Never seen.
    Unknown,
}

/// Why a map could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// A YAML line is wrong (line 0: the file as a whole).
    #[error("{source_name}{}: {message}", if *line > 0 { format!(":{line}") } else { String::new() })]
    Yaml {
        /// The YAML file.
        source_name: String,
        /// 1-based line, or 0.
        line: usize,
        /// What was wrong.
        message: String,
    },
    /// The image could not be read or written.
    #[error("{}: {message}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// The file system said no.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
}

/// An occupancy grid: each cell −1 (unknown) or 0–100 (percent occupied), row 0 at the bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyMap {
    /// Where the grid lies.
    pub geometry: GridGeometry,
    /// Row-major cells, row 0 at the bottom.
    pub cells: Vec<i8>,
    /// Occupancy above which a cell counts as occupied (0–1).
    pub occupied_thresh: f64,
    /// Occupancy below which a cell counts as free (0–1).
    pub free_thresh: f64,
}

impl OccupancyMap {
    /// An all-unknown map.
    pub fn unknown(geometry: GridGeometry) -> Self {
        OccupancyMap { geometry, cells: vec![-1; geometry.len()], occupied_thresh: 0.65, free_thresh: 0.196 }
    }

    /// The raw value of a cell.
    pub fn value(&self, col: usize, row: usize) -> i8 {
        self.cells[self.geometry.index(col, row)]
    }

    /// What a cell is.
    pub fn cell(&self, col: usize, row: usize) -> Cell {
        match self.value(col, row) {
            v if v < 0 => Cell::Unknown,
            v if f64::from(v) > self.occupied_thresh * 100.0 => Cell::Occupied,
            v if f64::from(v) < self.free_thresh * 100.0 => Cell::Free,
            _ => Cell::Unknown,
        }
    }

    /// What lies at a world point (`Unknown` off the map).
    pub fn cell_at(&self, x: f64, y: f64) -> Cell {
        self.geometry.cell_of(x, y).map_or(Cell::Unknown, |(c, r)| self.cell(c, r))
    }

    /// Reads a map_server map from its YAML file (the image path is relative to it).
    pub fn load(yaml_path: &Path) -> Result<OccupancyMap, MapError> {
        let text = std::fs::read_to_string(yaml_path)
            .map_err(|source| MapError::Io { path: yaml_path.to_owned(), source })?;
        let yaml = MapYaml::parse(&yaml_path.display().to_string(), &text)?;
        if yaml.origin[2] != 0.0 {
            return Err(MapError::Yaml {
                source_name: yaml_path.display().to_string(),
                line: 0,
                message: format!("origin yaw {} is not supported (only axis-aligned maps)", yaml.origin[2]),
            });
        }
        let image_path = yaml_path.parent().unwrap_or(Path::new(".")).join(&yaml.image);
        let image = image::open(&image_path)
            .map_err(|e| MapError::Image { path: image_path.clone(), message: e.to_string() })?
            .into_luma8();
        Ok(Self::from_image(&yaml, image.width() as usize, image.height() as usize, image.as_raw()))
    }

    /// Builds a map from the YAML's settings and the image's grey levels (first line = top).
    pub fn from_image(yaml: &MapYaml, width: usize, height: usize, grey: &[u8]) -> OccupancyMap {
        let geometry = GridGeometry {
            resolution: yaml.resolution,
            width,
            height,
            origin_x: yaml.origin[0],
            origin_y: yaml.origin[1],
        };
        let mut cells = vec![-1i8; width * height];
        for row in 0..height {
            let line = height - 1 - row;
            for col in 0..width {
                let v = grey[line * width + col];
                cells[geometry.index(col, row)] = occupancy_of(v, yaml);
            }
        }
        OccupancyMap { geometry, cells, occupied_thresh: yaml.occupied_thresh, free_thresh: yaml.free_thresh }
    }

    /// Grey levels of the map as a trinary map_server image (254 free, 0 occupied, 205
    /// unknown; graded values in between), first line = top.
    pub fn to_grey(&self) -> Vec<u8> {
        let g = self.geometry;
        let mut out = vec![205u8; g.len()];
        for row in 0..g.height {
            let line = g.height - 1 - row;
            for col in 0..g.width {
                out[line * g.width + col] = match self.cell(col, row) {
                    Cell::Free => 254,
                    Cell::Occupied => 0,
                    Cell::Unknown => 205,
                };
            }
        }
        out
    }

    /// The YAML that describes this map's image `image_name`.
    pub fn yaml(&self, image_name: &str) -> MapYaml {
        MapYaml {
            image: image_name.to_owned(),
            resolution: self.geometry.resolution,
            origin: [self.geometry.origin_x, self.geometry.origin_y, 0.0],
            negate: false,
            occupied_thresh: self.occupied_thresh,
            free_thresh: self.free_thresh,
            mode: MapMode::Trinary,
        }
    }

    /// Writes `dir/stem.pgm` and `dir/stem.yaml` (trinary).
    pub fn save(&self, dir: &Path, stem: &str) -> Result<(), MapError> {
        let image_name = format!("{stem}.pgm");
        let image_path = dir.join(&image_name);
        let g = self.geometry;
        let mut pgm = format!("P5\n{} {}\n255\n", g.width, g.height).into_bytes();
        pgm.extend(self.to_grey());
        std::fs::write(&image_path, pgm)
            .map_err(|source| MapError::Io { path: image_path.clone(), source })?;
        let yaml_path = dir.join(format!("{stem}.yaml"));
        std::fs::write(&yaml_path, self.yaml(&image_name).to_text())
            .map_err(|source| MapError::Io { path: yaml_path, source })
    }
}

/// map_server's rule: occupancy p = (255 − v) / 255 (or v / 255 when negated).
fn occupancy_of(v: u8, yaml: &MapYaml) -> i8 {
    if yaml.mode == MapMode::Raw {
        return if v <= 100 { v as i8 } else { -1 };
    }
    let p = if yaml.negate { f64::from(v) / 255.0 } else { (255.0 - f64::from(v)) / 255.0 };
    if p > yaml.occupied_thresh {
        100
    } else if p < yaml.free_thresh {
        0
    } else if yaml.mode == MapMode::Scale {
        (99.0 * (p - yaml.free_thresh) / (yaml.occupied_thresh - yaml.free_thresh)).round() as i8
    } else {
        -1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saves_and_loads_trinary_with_row_zero_at_the_bottom() {
        let g = GridGeometry { resolution: 0.1, width: 3, height: 2, origin_x: -0.5, origin_y: 1.0 };
        let mut map = OccupancyMap::unknown(g);
        map.cells[g.index(0, 0)] = 100; // bottom-left occupied
        map.cells[g.index(2, 1)] = 0; // top-right free
        let dir = tempfile::tempdir().unwrap();
        map.save(dir.path(), "map").unwrap();
        let pgm = std::fs::read(dir.path().join("map.pgm")).unwrap();
        assert!(pgm.starts_with(b"P5"));
        // The image's last line is the bottom row: its first pixel is the occupied cell.
        assert_eq!(&pgm[pgm.len() - 6..], &[205, 205, 254, 0, 205, 205]);
        let back = OccupancyMap::load(&dir.path().join("map.yaml")).unwrap();
        assert_eq!(back.geometry, g);
        assert_eq!(back.cell(0, 0), Cell::Occupied);
        assert_eq!(back.cell(2, 1), Cell::Free);
        assert_eq!(back.cell(1, 1), Cell::Unknown);
        assert_eq!(back.cell_at(-0.45, 1.05), Cell::Occupied);
    }

    #[test]
    fn missing_image_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let yaml = dir.path().join("m.yaml");
        std::fs::write(&yaml, "image: nope.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n").unwrap();
        let e = OccupancyMap::load(&yaml).unwrap_err().to_string();
        assert!(e.contains("nope.pgm"), "{e}");
    }
}
