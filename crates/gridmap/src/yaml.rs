//! The map_server YAML file: a handful of flat `key: value` lines, parsed strictly with errors
//! that name the line.

use std::fmt::Write as _;

use crate::MapError;
use crate::map::MapMode;

/// The contents of a map_server YAML file.
#[derive(Clone, Debug, PartialEq)]
pub struct MapYaml {
    /// The image file, relative to the YAML file's folder.
    pub image: String,
    /// Metres per cell.
    pub resolution: f64,
    /// Pose of the lower-left pixel: x, y (metres), yaw (radians).
    pub origin: [f64; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Occupancy above which a cell is occupied.
    pub occupied_thresh: f64,
    /// Occupancy below which a cell is free.
    pub free_thresh: f64,
    /// How grey levels map to occupancy.
    pub mode: MapMode,
}

impl MapYaml {
    /// Parses a map_server YAML text; `source` names it in errors.
    pub fn parse(source: &str, text: &str) -> Result<MapYaml, MapError> {
        let err =
            |line: usize, message: String| MapError::Yaml { source_name: source.to_owned(), line, message };
        let mut image = None;
        let mut resolution = None;
        let mut origin = None;
        let mut negate = false;
        let mut occupied_thresh = 0.65;
        let mut free_thresh = 0.196;
        let mut mode = MapMode::Trinary;
        for (i, raw) in text.lines().enumerate() {
            let line_no = i + 1;
            let line = raw.split_once('#').map_or(raw, |(a, _)| a).trim();
            if line.is_empty() || line == "---" {
                continue;
            }
            let (key, value) = line
                .split_once(':')
                .ok_or_else(|| err(line_no, format!("expected `key: value`, found {line:?}")))?;
            let value = value.trim().trim_matches(|c| c == '"' || c == '\'');
            let number = |v: &str| -> Result<f64, MapError> {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| err(line_no, format!("{key}: expected a number, found {v:?}")))
            };
            match key.trim() {
                "image" => image = Some(value.to_owned()),
                "resolution" => {
                    let r = number(value)?;
                    if r <= 0.0 {
                        return Err(err(line_no, format!("resolution must be positive, found {r}")));
                    }
                    resolution = Some(r);
                }
                "origin" => {
                    let inner =
                        value.strip_prefix('[').and_then(|v| v.strip_suffix(']')).ok_or_else(|| {
                            err(line_no, format!("origin: expected [x, y, yaw], found {value:?}"))
                        })?;
                    let parts: Vec<&str> = inner.split(',').collect();
                    if parts.len() != 3 {
                        return Err(err(
                            line_no,
                            format!("origin: expected 3 numbers, found {}", parts.len()),
                        ));
                    }
                    origin = Some([number(parts[0])?, number(parts[1])?, number(parts[2])?]);
                }
                "negate" => {
                    negate = match value {
                        "0" | "false" => false,
                        "1" | "true" => true,
                        v => return Err(err(line_no, format!("negate: expected 0 or 1, found {v:?}"))),
                    }
                }
                "occupied_thresh" => occupied_thresh = number(value)?,
                "free_thresh" => free_thresh = number(value)?,
                "mode" => {
                    mode = match value {
                        "trinary" => MapMode::Trinary,
                        "scale" => MapMode::Scale,
                        "raw" => MapMode::Raw,
                        v => {
                            return Err(err(
                                line_no,
                                format!("mode: expected trinary, scale or raw, found {v:?}"),
                            ));
                        }
                    }
                }
                other => return Err(err(line_no, format!("unknown key {other:?}"))),
            }
        }
        let missing = |what: &str| MapError::Yaml {
            source_name: source.to_owned(),
            line: 0,
            message: format!("missing `{what}`"),
        };
        if !(0.0..=1.0).contains(&free_thresh)
            || !(0.0..=1.0).contains(&occupied_thresh)
            || free_thresh > occupied_thresh
        {
            return Err(MapError::Yaml {
                source_name: source.to_owned(),
                line: 0,
                message: format!(
                    "thresholds must satisfy 0 ≤ free_thresh ({free_thresh}) ≤ occupied_thresh ({occupied_thresh}) ≤ 1"
                ),
            });
        }
        Ok(MapYaml {
            image: image.ok_or_else(|| missing("image"))?,
            resolution: resolution.ok_or_else(|| missing("resolution"))?,
            origin: origin.ok_or_else(|| missing("origin"))?,
            negate,
            occupied_thresh,
            free_thresh,
            mode,
        })
    }

    /// The YAML text.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let mode = match self.mode {
            MapMode::Trinary => "trinary",
            MapMode::Scale => "scale",
            MapMode::Raw => "raw",
        };
        writeln!(s, "image: {}", self.image).unwrap();
        writeln!(s, "mode: {mode}").unwrap();
        writeln!(s, "resolution: {}", self.resolution).unwrap();
        writeln!(s, "origin: [{}, {}, {}]", self.origin[0], self.origin[1], self.origin[2]).unwrap();
        writeln!(s, "negate: {}", u8::from(self.negate)).unwrap();
        writeln!(s, "occupied_thresh: {}", self.occupied_thresh).unwrap();
        writeln!(s, "free_thresh: {}", self.free_thresh).unwrap();
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_map_server_file() {
        let text = "image: map.pgm\nresolution: 0.050000\norigin: [-10.0, -5.5, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
        let y = MapYaml::parse("m.yaml", text).unwrap();
        assert_eq!(y.image, "map.pgm");
        assert_eq!(y.origin, [-10.0, -5.5, 0.0]);
        assert_eq!(MapYaml::parse("m.yaml", &y.to_text()).unwrap(), y);
    }

    #[test]
    fn names_the_bad_line() {
        let e = MapYaml::parse("m.yaml", "image: a.pgm\nresolution: fast\n").unwrap_err().to_string();
        assert_eq!(e, "m.yaml:2: resolution: expected a number, found \"fast\"");
        let e = MapYaml::parse("m.yaml", "image: a.pgm\nresolution: 0.1\n").unwrap_err().to_string();
        assert_eq!(e, "m.yaml: missing `origin`");
        let e = MapYaml::parse("m.yaml", "colour: red\n").unwrap_err().to_string();
        assert_eq!(e, "m.yaml:1: unknown key \"colour\"");
    }
}
