//! The shape zoo (`[occluder] zoo = { kind, seed }`, `scenes/zoo/`): the
//! generator is deterministic and seed-sensitive; every shipped zoo scene loads
//! through the normal loader, fits inside r_min, and its occluder is a union of
//! closed, consistently and outward wound components with no zero-area triangle
//! and a triangle count within the budget; the files state and keep the split
//! (tuning seeds below `HELD_OUT_SEEDS_FROM`, test seeds from it, every kind in
//! both halves) and the bunny's set-up. The checks of closedness and winding
//! are written here, apart from the generator.

use rayvis::scene::occluder::MAX_PROCEDURAL_TRIANGLES;
use rayvis::scene::zoo::{self, ZooKind, HELD_OUT_SEEDS_FROM};
use rayvis::scene::{Geometry, Scene, SceneOverrides};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

fn zoo_directory() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/zoo")
}

/// Every `.toml` under `scenes/zoo/`, sorted by name.
fn zoo_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(zoo_directory())
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// The `(kind, seed)` a zoo scene file names, read as plain TOML.
fn kind_and_seed(path: &Path) -> (String, u64) {
    let text = std::fs::read_to_string(path).unwrap();
    let value: toml::Value = toml::from_str(&text).unwrap();
    let zoo = &value["occluder"]["zoo"];
    let kind = zoo["kind"].as_str().unwrap().to_string();
    let seed = zoo["seed"].as_integer().unwrap();
    (kind, u64::try_from(seed).unwrap())
}

/// The bytes of a geometry's vertices and triangles.
fn bytes_of(geometry: &Geometry) -> (Vec<u32>, Vec<u32>) {
    let positions = geometry
        .positions
        .iter()
        .flat_map(|p| p.to_array().map(f32::to_bits))
        .collect();
    let triangles = geometry.triangles.iter().flatten().copied().collect();
    (positions, triangles)
}

#[test]
fn the_generator_is_deterministic_and_different_seeds_give_different_shapes() {
    for kind in ZooKind::ALL {
        let first = bytes_of(&zoo::generate(kind, 3));
        let again = bytes_of(&zoo::generate(kind, 3));
        assert!(first == again, "{kind:?}: two runs differ");
        // On another thread (the generator owns its stream, nothing is shared).
        let elsewhere = std::thread::spawn(move || bytes_of(&zoo::generate(kind, 3)))
            .join()
            .unwrap();
        assert!(first == elsewhere, "{kind:?}: another thread differs");
        for other in [4, 1003] {
            let different = bytes_of(&zoo::generate(kind, other));
            assert!(
                first.0 != different.0,
                "{kind:?}: seeds 3 and {other} agree"
            );
        }
    }
}

#[test]
fn kinds_round_trip_through_their_names() {
    let names: BTreeSet<&str> = ZooKind::ALL.iter().map(|k| k.name()).collect();
    assert_eq!(names.len(), ZooKind::ALL.len());
    for kind in ZooKind::ALL {
        assert_eq!(ZooKind::from_name(kind.name()), Some(kind));
        assert!(ZooKind::names().contains(&format!("`{}`", kind.name())));
    }
    assert_eq!(ZooKind::from_name("Tree"), None);
}

/// A union-find root with path halving.
fn root(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Closed and consistently wound: every directed edge appears exactly once and
/// its reverse exactly once. Outward: every connected component (vertices
/// joined by edges) encloses a positive signed volume. Returns the components.
fn assert_closed_oriented_components(name: &str, geometry: &Geometry) -> usize {
    let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
    for t in &geometry.triangles {
        assert!(
            t[0] != t[1] && t[1] != t[2] && t[2] != t[0],
            "{name}: {t:?}"
        );
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    for (&(a, b), &count) in &directed {
        assert_eq!(count, 1, "{name}: edge {a}→{b} used {count} times");
        assert_eq!(
            directed.get(&(b, a)),
            Some(&1),
            "{name}: edge {a}→{b} has no twin (open or inconsistently wound)"
        );
    }
    let mut parent: Vec<usize> = (0..geometry.positions.len()).collect();
    for t in &geometry.triangles {
        for k in 1..3 {
            let (a, b) = (
                root(&mut parent, t[0] as usize),
                root(&mut parent, t[k] as usize),
            );
            parent[a] = b;
        }
    }
    let mut volumes: BTreeMap<usize, f64> = BTreeMap::new();
    for t in &geometry.triangles {
        let [a, b, c] = t.map(|i| geometry.positions[i as usize].as_dvec3());
        *volumes.entry(root(&mut parent, t[0] as usize)).or_default() += a.dot(b.cross(c)) / 6.0;
    }
    for (component, volume) in &volumes {
        assert!(
            *volume > 0.0,
            "{name}: component of vertex {component} has volume {volume}"
        );
    }
    volumes.len()
}

/// The smallest triangle area, in f64 from the f32 vertices.
fn smallest_area(geometry: &Geometry) -> f64 {
    geometry
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| geometry.positions[i as usize].as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn every_zoo_scene_loads_closed_outward_non_degenerate_and_within_budget() {
    let files = zoo_files();
    assert!(files.len() >= 24, "{} zoo scenes", files.len());
    for path in &files {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let scene =
            Scene::load(path, &SceneOverrides::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let geometry = &scene.geometry;
        let triangles = geometry.triangle_count() as u64;
        assert!(
            (1_000..=MAX_PROCEDURAL_TRIANGLES).contains(&triangles),
            "{name}: {triangles} triangles"
        );
        assert!(geometry.spheres.is_empty(), "{name}");
        let components = assert_closed_oriented_components(&name, geometry);
        assert!(components >= 1, "{name}");
        // Normalised to a box of half-diagonal 1 / (1 + α): the smallest
        // triangle stays far above f32's resolution of such coordinates.
        let area = smallest_area(geometry);
        assert!(area > 1e-10, "{name}: a triangle of area {area}");
        // Normalisation as for every occluder: centred, inside r_min = 1.
        let bounds = geometry.bounds();
        assert!(
            bounds.center().length() < 1e-5,
            "{name}: {}",
            bounds.center()
        );
        let limit = 1.0 / (1.0 + scene.sampling.alpha) + 1e-6;
        let farthest = geometry.farthest_vertex_distance_squared().sqrt();
        assert!(farthest <= limit, "{name}: a vertex at {farthest}");
        // The loader's shape is the generator's, normalised.
        let (kind, seed) = kind_and_seed(path);
        let generated = zoo::generate(ZooKind::from_name(&kind).unwrap(), seed);
        assert_eq!(generated.triangles, geometry.triangles, "{name}");
    }
}

#[test]
fn the_zoo_files_state_and_keep_the_split() {
    let mut halves: BTreeMap<&str, BTreeSet<String>> = BTreeMap::new();
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut pairs = BTreeSet::new();
    let bunny = scene_setup(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bunny.toml"));
    for path in zoo_files() {
        let file = path.file_stem().unwrap().to_string_lossy().into_owned();
        let parts: Vec<&str> = file.splitn(3, '_').collect();
        let [half, number, named_kind] = parts[..] else {
            panic!("{file}: not HALF_NN_KIND")
        };
        assert!(number.len() == 2 && number.parse::<u32>().is_ok(), "{file}");
        let (kind, seed) = kind_and_seed(&path);
        assert_eq!(named_kind, kind, "{file}: the name says {named_kind}");
        let half = match half {
            "tune" => "tune",
            "test" => "test",
            other => panic!("{file}: half {other:?} is neither tune nor test"),
        };
        assert_eq!(
            half == "test",
            zoo::is_held_out(seed),
            "{file}: seed {seed} against the split at {HELD_OUT_SEEDS_FROM}"
        );
        assert!(
            pairs.insert((kind.clone(), seed)),
            "{file}: repeats a shape"
        );
        halves.entry(half).or_default().insert(kind);
        *counts.entry(half).or_default() += 1;
        assert_eq!(scene_setup(&path), bunny, "{file}: not the bunny's set-up");
    }
    let every_kind: BTreeSet<String> = ZooKind::ALL.iter().map(|k| k.name().to_string()).collect();
    for half in ["tune", "test"] {
        assert_eq!(halves[half], every_kind, "{half} lacks a kind");
        assert!(counts[half] >= 12, "{half}: {} files", counts[half]);
    }
    assert_eq!(counts["tune"], counts["test"]);
}

/// A scene file's tables other than `[occluder]` and `description`.
fn scene_setup(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap();
    let mut table: toml::Table = toml::from_str(&text).unwrap();
    table.remove("occluder");
    table.remove("description");
    table
}

/// Embree and the BVH agree on a few thousand Algorithm-1 and camera rays of
/// every zoo scene, except at edges (the cross-check's band).
#[cfg(feature = "embree")]
#[test]
fn embree_and_the_bvh_agree_on_every_zoo_shape() {
    use rayvis::accel::bvh::Bvh;
    use rayvis::accel::embree::Embree;
    use rayvis::crosscheck::{crosscheck_backends, CrosscheckOptions};
    for path in zoo_files() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let scene = Scene::load(&path, &SceneOverrides::default()).unwrap();
        let embree = Embree::build(&scene.geometry).unwrap();
        let bvh = Bvh::build(&scene.geometry).unwrap();
        let options = CrosscheckOptions {
            rays: 3000,
            seed: 5,
            ..CrosscheckOptions::default()
        };
        let report = crosscheck_backends(
            &scene.geometry,
            &embree,
            &bvh,
            &scene.sampling,
            Some(&scene.camera),
            &options,
        )
        .unwrap();
        assert_eq!(report.mismatches_outside_edge_band, 0, "{name}: {report:?}");
        assert!(report.occluded_fraction > 0.0, "{name}: no ray occluded");
    }
}
