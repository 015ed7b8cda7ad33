//! World files: walls, boxes, tags, the robot's start and a route, in metres (TOML), or a ROS
//! map_server map as the occupancy to ray-cast against.
//!
//! ```toml
//! name = "seed-test1"
//! [robot]
//! x = 0.5
//! y = 0.0
//! theta_deg = 0.0
//! [[wall]]
//! material = "wall"          # wall | glass | door
//! thickness = 0.1            # metres (default 0.1; doors 0.04)
//! points = [[0, 1], [12, 1]]
//! closed = false
//! [[box]]
//! x = 3.0
//! y = 0.5
//! width = 0.6                # along its own x
//! depth = 0.4
//! angle_deg = 0.0
//! [[tag]]
//! epc = "300833b2ddd9014000000001"
//! x = 2.0
//! y = 0.94
//! height = 1.0
//! facing_deg = -90           # the direction the tag's face points
//! [route]
//! waypoints = [[1, 0], [10, 0]]
//! loop = false
//! [run]
//! drive = "hallway"          # hallway | route (defaults for `rfidbot sim`)
//! duration_s = 60
//! laps = 1
//! [map]
//! yaml = "floor.yaml"        # relative to the world file
//! ```

use std::ops::Range;
use std::path::{Path, PathBuf};

use rfidbot_gridmap::OccupancyMap;
use rfidbot_msgs::{Epc, Pose2};
use serde::Deserialize;
use toml::Spanned;

/// What a wall is made of: what it does to the laser, the robot and RFID.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Material {
    /// Stops the laser and the robot; attenuates RFID strongly.
    Wall,
    /// The laser passes through; stops the robot; attenuates RFID a little.
    Glass,
    /// A closed door: stops the laser and the robot; attenuates RFID moderately.
    Door,
}

impl Material {
    /// Whether the laser sees it.
    pub fn blocks_laser(self) -> bool {
        !matches!(self, Material::Glass)
    }
}

/// A wall: a polyline with a thickness.
#[derive(Clone, Debug, PartialEq)]
pub struct Wall {
    /// Material.
    pub material: Material,
    /// Thickness, metres.
    pub thickness: f64,
    /// Corner points of the centre line, metres.
    pub points: Vec<[f64; 2]>,
    /// Whether the last point joins the first.
    pub closed: bool,
}

impl Wall {
    /// The centre-line segments.
    pub fn segments(&self) -> Vec<([f64; 2], [f64; 2])> {
        let mut s: Vec<_> = self.points.windows(2).map(|w| (w[0], w[1])).collect();
        if self.closed && self.points.len() > 2 {
            s.push((self.points[self.points.len() - 1], self.points[0]));
        }
        s
    }
}

/// A free-standing rectangular obstacle.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxObstacle {
    /// Centre, metres.
    pub center: [f64; 2],
    /// Extent along the box's own x, metres.
    pub width: f64,
    /// Extent along the box's own y, metres.
    pub depth: f64,
    /// Rotation, radians.
    pub angle: f64,
}

impl BoxObstacle {
    /// The four corners, counter-clockwise.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.angle.sin_cos();
        let (hw, hd) = (self.width / 2.0, self.depth / 2.0);
        [[-hw, -hd], [hw, -hd], [hw, hd], [-hw, hd]]
            .map(|[x, y]| [self.center[0] + c * x - s * y, self.center[1] + s * x + c * y])
    }

    /// Whether a point lies inside.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let (s, c) = self.angle.sin_cos();
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
        lx.abs() <= self.width / 2.0 && ly.abs() <= self.depth / 2.0
    }
}

/// An RFID tag placed in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct Tag {
    /// EPC.
    pub epc: Epc,
    /// Position, metres.
    pub x: f64,
    /// Position, metres.
    pub y: f64,
    /// Height above the floor, metres.
    pub height: f64,
    /// Direction the tag's face points, radians.
    pub facing: f64,
}

/// How `rfidbot sim` drives by default.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DriveKind {
    /// Towards the centroid of free space.
    Hallway,
    /// Along the world's route.
    Route,
}

/// A route to follow.
#[derive(Clone, Debug, PartialEq)]
pub struct Route {
    /// Waypoints, metres.
    pub waypoints: Vec<[f64; 2]>,
    /// Whether the route returns to its first waypoint (a loop).
    pub is_loop: bool,
}

/// Defaults for a run of this world.
#[derive(Clone, Debug, PartialEq)]
pub struct RunDefaults {
    /// How to drive.
    pub drive: DriveKind,
    /// Simulated seconds.
    pub duration_s: f64,
    /// Laps of the route (route drive).
    pub laps: u32,
}

/// A world to simulate.
#[derive(Clone, Debug)]
pub struct World {
    /// Name.
    pub name: String,
    /// What it is.
    pub description: String,
    /// Where the robot starts.
    pub start: Pose2,
    /// Walls.
    pub walls: Vec<Wall>,
    /// Boxes.
    pub boxes: Vec<BoxObstacle>,
    /// Tags.
    pub tags: Vec<Tag>,
    /// A route, if any.
    pub route: Option<Route>,
    /// Run defaults.
    pub run: RunDefaults,
    /// An occupancy map to ray-cast against, if any.
    pub map: Option<OccupancyMap>,
}

/// Why a world file is not a world.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The file could not be read.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// Something in the file is wrong.
    #[error("{source_name}:{line}: {message}")]
    Invalid {
        /// The file.
        source_name: String,
        /// 1-based line.
        line: usize,
        /// What was wrong.
        message: String,
    },
    /// The map the world names could not be read.
    #[error("{0}")]
    Map(#[from] rfidbot_gridmap::MapError),
    /// No shipped world has that name, and no such file exists.
    #[error("no world file {0:?}, and no shipped world of that name (shipped: {names})", names = crate::shipped::NAMES.join(", "))]
    Unknown(String),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldDef {
    name: Option<String>,
    #[serde(default)]
    description: String,
    robot: Option<RobotDef>,
    #[serde(default)]
    wall: Vec<Spanned<WallDef>>,
    #[serde(default, rename = "box")]
    boxes: Vec<Spanned<BoxDef>>,
    #[serde(default)]
    tag: Vec<Spanned<TagDef>>,
    route: Option<Spanned<RouteDef>>,
    run: Option<RunDef>,
    map: Option<Spanned<MapDef>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotDef {
    x: f64,
    y: f64,
    #[serde(default)]
    theta_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WallDef {
    #[serde(default = "default_material")]
    material: Material,
    thickness: Option<f64>,
    points: Vec<[f64; 2]>,
    #[serde(default)]
    closed: bool,
}

fn default_material() -> Material {
    Material::Wall
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxDef {
    x: f64,
    y: f64,
    width: f64,
    depth: f64,
    #[serde(default)]
    angle_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TagDef {
    epc: String,
    x: f64,
    y: f64,
    #[serde(default = "default_tag_height")]
    height: f64,
    #[serde(default)]
    facing_deg: f64,
}

fn default_tag_height() -> f64 {
    1.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RouteDef {
    waypoints: Vec<[f64; 2]>,
    #[serde(default, rename = "loop")]
    is_loop: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RunDef {
    drive: Option<DriveKind>,
    duration_s: Option<f64>,
    laps: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapDef {
    yaml: String,
}

fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

impl World {
    /// A shipped world by name, or a world file by path (`.toml`, or a map_server `.yaml`).
    pub fn load(name_or_path: &str) -> Result<World, WorldError> {
        let path = Path::new(name_or_path);
        if path.exists() {
            return World::from_file(path);
        }
        match crate::shipped::text(name_or_path) {
            Some(text) => World::parse(&format!("{name_or_path} (shipped)"), text, None),
            None => Err(WorldError::Unknown(name_or_path.to_owned())),
        }
    }

    /// Reads a world file (`.toml`), or uses a map_server map (`.yaml`) as the whole world.
    pub fn from_file(path: &Path) -> Result<World, WorldError> {
        if path.extension().is_some_and(|e| e == "yaml" || e == "yml") {
            let map = OccupancyMap::load(path)?;
            let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            return Ok(World {
                name,
                description: format!("the map {}", path.display()),
                start: Pose2::default(),
                walls: vec![],
                boxes: vec![],
                tags: vec![],
                route: None,
                run: RunDefaults { drive: DriveKind::Hallway, duration_s: 60.0, laps: 1 },
                map: Some(map),
            });
        }
        let text = std::fs::read_to_string(path)
            .map_err(|source| WorldError::Io { path: path.to_owned(), source })?;
        World::parse(&path.display().to_string(), &text, path.parent())
    }

    /// Parses a world file's text; `dir` resolves a `[map]`'s path.
    pub fn parse(source: &str, text: &str, dir: Option<&Path>) -> Result<World, WorldError> {
        let invalid = |span: Range<usize>, message: String| WorldError::Invalid {
            source_name: source.to_owned(),
            line: line_of(text, span.start),
            message,
        };
        let def: WorldDef = toml::from_str(text).map_err(|e| WorldError::Invalid {
            source_name: source.to_owned(),
            line: e.span().map_or(1, |s| line_of(text, s.start)),
            message: e.message().trim().to_owned(),
        })?;
        let robot = def.robot.unwrap_or(RobotDef { x: 0.0, y: 0.0, theta_deg: 0.0 });
        let start = Pose2::new(robot.x, robot.y, robot.theta_deg.to_radians());

        let mut walls = Vec::new();
        for w in &def.wall {
            let span = w.span();
            let d = w.get_ref();
            let wall = Wall {
                material: d.material,
                thickness: d.thickness.unwrap_or(if d.material == Material::Door { 0.04 } else { 0.1 }),
                points: d.points.clone(),
                closed: d.closed,
            };
            if wall.points.len() < 2 {
                return Err(invalid(span, "a wall needs at least two points".into()));
            }
            if !(wall.thickness > 0.0 && wall.thickness < 2.0) {
                return Err(invalid(span, format!("wall thickness {} m is not in (0, 2)", wall.thickness)));
            }
            if let Some((a, b)) = self_intersection(&wall) {
                return Err(invalid(
                    span,
                    format!("the wall crosses itself (its segments {} and {} intersect)", a + 1, b + 1),
                ));
            }
            walls.push(wall);
        }
        let mut boxes = Vec::new();
        for b in &def.boxes {
            let d = b.get_ref();
            if !(d.width > 0.0 && d.depth > 0.0) {
                return Err(invalid(b.span(), "a box needs a positive width and depth".into()));
            }
            boxes.push(BoxObstacle {
                center: [d.x, d.y],
                width: d.width,
                depth: d.depth,
                angle: d.angle_deg.to_radians(),
            });
        }
        let mut tags: Vec<Tag> = Vec::new();
        for t in &def.tag {
            let span = t.span();
            let d = t.get_ref();
            let epc: Epc =
                d.epc.parse().map_err(|e| invalid(span.clone(), format!("tag epc {:?}: {e}", d.epc)))?;
            if tags.iter().any(|o| o.epc == epc) {
                return Err(invalid(span, format!("tag {epc} appears twice")));
            }
            let p = [d.x, d.y];
            for (wi, wall) in walls.iter().enumerate() {
                for (a, b) in wall.segments() {
                    if point_segment_distance(p, a, b) < wall.thickness / 2.0 - 1e-3 {
                        let line = line_of(text, def.wall[wi].span().start);
                        return Err(invalid(
                            span,
                            format!("tag {epc} at ({}, {}) is inside the wall of line {line}", d.x, d.y),
                        ));
                    }
                }
            }
            if let Some(bi) = boxes.iter().position(|b| b.contains(p)) {
                let line = line_of(text, def.boxes[bi].span().start);
                return Err(invalid(
                    span,
                    format!("tag {epc} at ({}, {}) is inside the box of line {line}", d.x, d.y),
                ));
            }
            if !(0.0..=3.0).contains(&d.height) {
                return Err(invalid(span, format!("tag height {} m is not in [0, 3]", d.height)));
            }
            tags.push(Tag { epc, x: d.x, y: d.y, height: d.height, facing: d.facing_deg.to_radians() });
        }
        let route = match def.route {
            Some(r) => {
                let span = r.span();
                let d = r.into_inner();
                if d.waypoints.len() < 2 {
                    return Err(invalid(span, "a route needs at least two waypoints".into()));
                }
                Some(Route { waypoints: d.waypoints, is_loop: d.is_loop })
            }
            None => None,
        };
        let run_def = def.run.unwrap_or(RunDef { drive: None, duration_s: None, laps: None });
        let run = RunDefaults {
            drive: run_def.drive.unwrap_or(if route.is_some() {
                DriveKind::Route
            } else {
                DriveKind::Hallway
            }),
            duration_s: run_def.duration_s.unwrap_or(60.0),
            laps: run_def.laps.unwrap_or(1),
        };
        let map = match def.map {
            Some(m) => {
                let path = dir.unwrap_or(Path::new(".")).join(&m.get_ref().yaml);
                Some(OccupancyMap::load(&path).map_err(|e| invalid(m.span(), e.to_string()))?)
            }
            None => None,
        };
        let world = World {
            name: def.name.unwrap_or_else(|| source.to_owned()),
            description: def.description,
            start,
            walls,
            boxes,
            tags,
            route,
            run,
            map,
        };
        Ok(world)
    }
}

/// Distance from a point to a segment.
pub(crate) fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t =
        if len2 == 0.0 { 0.0 } else { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) };
    let (cx, cy) = (a[0] + t * dx, a[1] + t * dy);
    ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt()
}

/// Whether segments `ab` and `cd` intersect (touching counts).
pub(crate) fn segments_intersect(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let cross =
        |o: [f64; 2], p: [f64; 2], q: [f64; 2]| (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]);
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        r[0] >= p[0].min(q[0]) && r[0] <= p[0].max(q[0]) && r[1] >= p[1].min(q[1]) && r[1] <= p[1].max(q[1])
    };
    (d1 == 0.0 && on(c, d, a))
        || (d2 == 0.0 && on(c, d, b))
        || (d3 == 0.0 && on(a, b, c))
        || (d4 == 0.0 && on(a, b, d))
}

fn self_intersection(wall: &Wall) -> Option<(usize, usize)> {
    let segs = wall.segments();
    let n = segs.len();
    for i in 0..n {
        for j in i + 1..n {
            let adjacent = j == i + 1 || (wall.closed && i == 0 && j == n - 1);
            if adjacent {
                // Adjacent segments share a point; they cross only if they fold back on each other.
                let (a, b) = segs[i];
                let (_, d) = segs[j];
                let (u, v) = ([b[0] - a[0], b[1] - a[1]], [d[0] - b[0], d[1] - b[1]]);
                let cross = u[0] * v[1] - u[1] * v[0];
                let dot = u[0] * v[0] + u[1] * v[1];
                if j == i + 1 && cross.abs() < 1e-12 && dot < 0.0 {
                    return Some((i, j));
                }
                continue;
            }
            let (a, b) = segs[i];
            let (c, d) = segs[j];
            if segments_intersect(a, b, c, d) {
                return Some((i, j));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
name = "t"
[robot]
x = 0.5
y = 0.0
[[wall]]
points = [[0, 1], [10, 1]]
[[wall]]
material = "glass"
points = [[0, -1], [10, -1]]
[[tag]]
epc = "1144"
x = 2.0
y = 0.94
facing_deg = -90
"#;

    #[test]
    fn parses_a_world() {
        let w = World::parse("t.toml", GOOD, None).unwrap();
        assert_eq!(w.walls.len(), 2);
        assert_eq!(w.walls[1].material, Material::Glass);
        assert_eq!(w.tags[0].epc.as_str(), "1144");
        assert!((w.tags[0].facing + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(w.run.drive, DriveKind::Hallway);
    }

    fn error_of(text: &str) -> String {
        World::parse("w.toml", text, None).unwrap_err().to_string()
    }

    #[test]
    fn unknown_material_names_the_line() {
        let e = error_of("[[wall]]\nmaterial = \"cheese\"\npoints = [[0, 0], [1, 0]]\n");
        assert!(e.starts_with("w.toml:2: unknown variant `cheese`"), "{e}");
    }

    #[test]
    fn self_intersecting_wall_names_the_line() {
        let e = error_of(
            "[[wall]]\npoints = [[0, 0], [1, 0]]\n\n[[wall]]\npoints = [[0, 0], [2, 2], [2, 0], [0, 2]]\n",
        );
        assert_eq!(e, "w.toml:4: the wall crosses itself (its segments 1 and 3 intersect)");
        let e = error_of("[[wall]]\npoints = [[0, 0], [2, 0], [1, 0]]\n");
        assert!(e.contains("crosses itself"), "{e}");
    }

    #[test]
    fn tag_inside_a_wall_names_both_lines() {
        let e = error_of("[[wall]]\npoints = [[0, 1], [10, 1]]\n[[tag]]\nepc = \"aa\"\nx = 2.0\ny = 1.02\n");
        assert_eq!(e, "w.toml:3: tag aa at (2, 1.02) is inside the wall of line 1");
        let e = error_of(
            "[[box]]\nx = 0\ny = 0\nwidth = 1\ndepth = 1\n[[tag]]\nepc = \"aa\"\nx = 0.1\ny = 0.1\n",
        );
        assert_eq!(e, "w.toml:6: tag aa at (0.1, 0.1) is inside the box of line 1");
    }

    #[test]
    fn other_mistakes() {
        assert!(error_of("[[tag]]\nepc = \"xyz\"\nx = 0\ny = 0\n").contains("non-hexadecimal"));
        assert!(error_of("colour = 1\n").starts_with("w.toml:1: unknown field `colour`"));
        assert!(error_of("[[wall]]\npoints = [[0, 0]]\n").contains("at least two points"));
        let dup = "[[tag]]\nepc = \"aa\"\nx = 0\ny = 0\n[[tag]]\nepc = \"aa\"\nx = 1\ny = 0\n";
        assert_eq!(error_of(dup), "w.toml:5: tag aa appears twice");
    }

    #[test]
    fn geometry_helpers() {
        assert!(segments_intersect([0.0, 0.0], [2.0, 2.0], [0.0, 2.0], [2.0, 0.0]));
        assert!(!segments_intersect([0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]));
        assert!((point_segment_distance([0.5, 1.0], [0.0, 0.0], [1.0, 0.0]) - 1.0).abs() < 1e-12);
        assert!((point_segment_distance([2.0, 0.0], [0.0, 0.0], [1.0, 0.0]) - 1.0).abs() < 1e-12);
        let b =
            BoxObstacle { center: [1.0, 1.0], width: 2.0, depth: 1.0, angle: std::f64::consts::FRAC_PI_2 };
        assert!(b.contains([1.0, 1.9]) && !b.contains([1.9, 1.0]));
    }
}
