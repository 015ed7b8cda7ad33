//! The worlds that ship with rfidbot (`fixtures/worlds/`, made by `tools/make_worlds.py`).

/// Names of the shipped worlds.
pub const NAMES: [&str; 7] =
    ["seed-test1", "seed-test2", "seed-test3", "hospital", "ring-420m", "hall-ring", "office-grid"];

/// The text of a shipped world.
pub fn text(name: &str) -> Option<&'static str> {
    Some(match name {
        "seed-test1" => include_str!("../../../fixtures/worlds/seed-test1.toml"),
        "seed-test2" => include_str!("../../../fixtures/worlds/seed-test2.toml"),
        "seed-test3" => include_str!("../../../fixtures/worlds/seed-test3.toml"),
        "hospital" => include_str!("../../../fixtures/worlds/hospital.toml"),
        "ring-420m" => include_str!("../../../fixtures/worlds/ring-420m.toml"),
        "hall-ring" => include_str!("../../../fixtures/worlds/hall-ring.toml"),
        "office-grid" => include_str!("../../../fixtures/worlds/office-grid.toml"),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::World;

    #[test]
    fn every_shipped_world_loads_and_has_its_tags() {
        let tags: Vec<usize> = NAMES.iter().map(|n| World::load(n).unwrap().tags.len()).collect();
        assert_eq!(tags, vec![5, 10, 16, 40, 0, 0, 0]);
        // The long loop: 420 m round, its corridors 2.5 m wide, door jambs 20–60 m apart.
        let ring = World::load("ring-420m").unwrap();
        assert_eq!(ring.route.as_ref().unwrap().waypoints.len(), 4);
        assert!(ring.walls.len() > 20, "{}", ring.walls.len());
        // Several loops: round the edge and across both ways, between blocks of rooms.
        let office = World::load("office-grid").unwrap();
        assert_eq!(office.route.as_ref().unwrap().waypoints.len(), 7);
        assert!(office.walls.len() > 100, "{}", office.walls.len());
        let w = World::load("seed-test3").unwrap();
        assert!(w.walls.iter().any(|w| w.material == crate::Material::Glass));
        assert_eq!(w.route.as_ref().unwrap().waypoints.len(), 4);
    }

    #[test]
    fn unknown_names_list_the_shipped_ones() {
        let e = World::load("nowhere").unwrap_err().to_string();
        assert!(
            e.contains("seed-test1, seed-test2, seed-test3, hospital, ring-420m, hall-ring, office-grid"),
            "{e}"
        );
    }
}
