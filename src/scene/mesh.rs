//! OBJ mesh loading (tobj 4) and validation.
//!
//! Contract: [`load_obj`] either returns a triangle mesh whose every vertex is
//! finite and whose every index is in range, or an [`Error::Input`] whose message
//! names the file and, where the fault sits on one line, the line (`file: line N:
//! …`). It never panics, whatever the bytes.
//!
//! How: the text is checked first (readable, not a directory, UTF-8, no NUL bytes;
//! a UTF-8 byte order mark is dropped) and every line is pre-scanned here before
//! tobj sees it, because tobj lets NaN/∞ through, reports errors without a line,
//! and can panic on out-of-range indices. Indices follow the OBJ rules: 1-based,
//! negative ones count back from the last element defined so far, 0 is invalid,
//! and a face may only use elements defined above it (texture-coordinate and
//! normal indices are checked the same way, then dropped). tobj then parses the
//! sanitised text (plain `v x y z` lines, faces of absolute position indices,
//! `o`/`g` lines) with `single_index: true` and `triangulate: false`; polygons with
//! more than three corners are triangulated here by ear clipping in the polygon's
//! own plane (tobj's fan is wrong for concave polygons), with the work per file
//! bounded ([`crate::scene::triangulate`]: a file whose polygons need more is an
//! error naming the line of the face that ran out). Several objects or
//! groups are merged into one mesh; points (`p`) and lines (`l`) are checked,
//! counted and ignored; CRLF line ends load as LF; `#` starts a comment anywhere
//! on a line. Degenerate (zero-area) triangles mixed with good ones are kept and
//! counted; a mesh with no triangle, or only degenerate ones, is an error.

use crate::scene::triangulate::{triangulate_polygon_within, EarTestBudget, EAR_TESTS_PER_FILE};
use crate::scene::Geometry;
use crate::{Error, Result};

pub use crate::scene::triangulate::triangulate_polygon;
use glam::{DVec3, Vec3};
use std::io::Write;
use std::path::Path;

/// A loaded, validated triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (all finite).
    pub positions: Vec<Vec3>,
    /// Triangles as indices into `positions` (all in range).
    pub triangles: Vec<[u32; 3]>,
    /// How many triangles have zero area (kept, see [`is_degenerate`]).
    pub degenerate_triangles: usize,
    /// How many polygons with more than three corners were triangulated.
    pub polygons_triangulated: usize,
    /// How many objects/groups tobj reported.
    pub objects: usize,
}

impl Mesh {
    /// The mesh as occluder geometry (no spheres).
    pub fn into_geometry(self) -> Geometry {
        Geometry {
            positions: self.positions,
            triangles: self.triangles,
            spheres: Vec::new(),
        }
    }
}

/// True when the triangle has zero area (computed in f64) or repeats a vertex.
pub fn is_degenerate(vertices: [Vec3; 3]) -> bool {
    let [a, b, c] = vertices.map(|v| v.as_dvec3());
    (b - a).cross(c - a) == DVec3::ZERO
}

/// Number of degenerate triangles in `geometry`.
pub fn count_degenerate(geometry: &Geometry) -> usize {
    (0..geometry.triangle_count())
        .filter(|&i| is_degenerate(geometry.triangle(i)))
        .count()
}

/// Read the bytes of `path`, a regular file of at most `limit` bytes (`what`
/// names it): input errors for a missing file, a directory, a device or FIFO,
/// a file over the cap, or one that cannot be read
/// ([`crate::support::input::read_regular`]).
pub fn read_input_file(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>> {
    crate::support::input::read_regular(path, limit, what)
}

/// Load and validate an OBJ file (a regular file of at most
/// [`crate::support::input::MESH_FILE_LIMIT`]). Returns the mesh and the file's
/// bytes (for content hashes).
pub fn load_obj(path: &Path) -> Result<(Mesh, Vec<u8>)> {
    let bytes = read_input_file(path, crate::support::input::MESH_FILE_LIMIT, "a mesh file")?;
    let mesh = parse_obj(path, &bytes)?;
    Ok((mesh, bytes))
}

/// Decode `bytes` as UTF-8 text for a file named `path`: refuses NUL bytes (binary
/// content) and invalid UTF-8 naming the line, drops a byte order mark.
pub fn decode_text<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str> {
    let line_of = |offset: usize| 1 + bytes[..offset].iter().filter(|&&b| b == b'\n').count();
    if let Some(offset) = bytes.iter().position(|&b| b == 0) {
        return Err(Error::in_file(
            path,
            format!(
                "line {}: binary content (NUL byte), expected a text file",
                line_of(offset)
            ),
        ));
    }
    let text = std::str::from_utf8(bytes).map_err(|e| {
        Error::in_file(
            path,
            format!(
                "line {}: not UTF-8 text (invalid byte at offset {})",
                line_of(e.valid_up_to()),
                e.valid_up_to()
            ),
        )
    })?;
    Ok(text.strip_prefix('\u{feff}').unwrap_or(text))
}

/// What the pre-scan counted.
#[derive(Default)]
struct ScanCounts {
    positions: usize,
    texcoords: usize,
    normals: usize,
    faces: usize,
    lines: usize,
    points: usize,
    /// Line number of every face with more than three corners, in file order.
    polygon_lines: Vec<usize>,
}

/// Parse and validate OBJ `bytes` read from `path` (used in messages).
pub fn parse_obj(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    let text = decode_text(path, bytes)?;
    let (counts, text) = prescan(path, text)?;
    if counts.faces == 0 {
        return Err(Error::in_file(
            path,
            format!(
                "no triangles: the file holds {} vertices, {} faces, {} line elements (l) and {} point elements (p)",
                counts.positions, counts.faces, counts.lines, counts.points
            ),
        ));
    }
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = std::io::Cursor::new(text.as_bytes());
    // Materials are irrelevant to visibility: refuse to open any .mtl file.
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| Error::in_file(path, format!("OBJ parse error: {e}")))?;

    let mut mesh = Mesh {
        objects: models.len(),
        ..Mesh::default()
    };
    let mut polygons = Polygons {
        lines: &counts.polygon_lines,
        budget: EarTestBudget(EAR_TESTS_PER_FILE),
    };
    for model in &models {
        append_model(path, &model.mesh, &mut mesh, &mut polygons)?;
    }
    if mesh.triangles.is_empty() {
        return Err(Error::in_file(path, "no triangles in the file"));
    }
    mesh.degenerate_triangles = mesh
        .triangles
        .iter()
        .filter(|t| is_degenerate(t.map(|i| mesh.positions[i as usize])))
        .count();
    if mesh.degenerate_triangles == mesh.triangles.len() {
        return Err(Error::in_file(
            path,
            format!(
                "all {} triangles are degenerate (zero area)",
                mesh.triangles.len()
            ),
        ));
    }
    Ok(mesh)
}

/// The file's polygons (faces of more than three corners) as they are triangulated.
struct Polygons<'a> {
    /// Their line numbers in file order (tobj keeps faces in file order).
    lines: &'a [usize],
    /// Ear-test units left for the file.
    budget: EarTestBudget,
}

/// Append one tobj mesh to `mesh`, triangulating polygons.
fn append_model(
    path: &Path,
    source: &tobj::Mesh,
    mesh: &mut Mesh,
    polygons: &mut Polygons,
) -> Result<()> {
    let base = mesh.positions.len();
    if !source.positions.len().is_multiple_of(3) {
        return Err(Error::in_file(
            path,
            "OBJ parse error: ragged position list",
        ));
    }
    for xyz in source.positions.chunks_exact(3) {
        let p = Vec3::new(xyz[0], xyz[1], xyz[2]);
        // The pre-scan refused these already; keep the invariant local anyway.
        if !p.is_finite() {
            return Err(Error::in_file(path, "vertex coordinate is not finite"));
        }
        mesh.positions.push(p);
    }
    let vertex_count = mesh.positions.len() - base;
    let index = |i: u32| -> Result<u32> {
        if (i as usize) < vertex_count {
            u32::try_from(base + i as usize)
                .map_err(|_| Error::in_file(path, "more than 2^32 vertices"))
        } else {
            Err(Error::in_file(path, "OBJ parse error: index out of range"))
        }
    };
    if source.face_arities.is_empty() {
        if !source.indices.len().is_multiple_of(3) {
            return Err(Error::in_file(path, "OBJ parse error: ragged index list"));
        }
        for t in source.indices.chunks_exact(3) {
            mesh.triangles
                .push([index(t[0])?, index(t[1])?, index(t[2])?]);
        }
        return Ok(());
    }
    let mut next = 0usize;
    for &arity in &source.face_arities {
        let end = next + arity as usize;
        let Some(face) = source.indices.get(next..end) else {
            return Err(Error::in_file(path, "OBJ parse error: face list truncated"));
        };
        next = end;
        let face: Vec<u32> = face.iter().map(|&i| index(i)).collect::<Result<_>>()?;
        match face.len() {
            0..=2 => {} // points and lines are ignored
            3 => mesh.triangles.push([face[0], face[1], face[2]]),
            _ => {
                let corners: Vec<Vec3> = face.iter().map(|&i| mesh.positions[i as usize]).collect();
                let triangles = triangulate_polygon_within(&corners, &mut polygons.budget)
                    .map_err(|_| {
                        let line = polygons.lines.get(mesh.polygons_triangulated);
                        let at = line.map_or(String::new(), |n| format!("line {n}: "));
                        Error::in_file(
                            path,
                            format!(
                                "{at}face of {} corners: triangulating this file's polygons needs more than {EAR_TESTS_PER_FILE} ear tests (the limit that keeps loading fast); split large concave polygons into triangles",
                                corners.len()
                            ),
                        )
                    })?;
                for [a, b, c] in triangles {
                    mesh.triangles.push([face[a], face[b], face[c]]);
                }
                mesh.polygons_triangulated += 1;
            }
        }
    }
    Ok(())
}

/// Pre-scan the text: check every `v` line (3 finite coordinates, optionally a
/// weight w or an RGB colour), `vt`/`vn` line (numbers) and `f`/`l` line (every
/// index valid under the OBJ rules), and build the text tobj will read: vertex
/// lines as plain `v x y z` (w already divided out, colours dropped), faces as
/// absolute 1-based position indices, `o`/`g` lines kept, everything else blanked
/// (one output line per input line). tobj then never sees a value or an index
/// that could make it fail or panic.
fn prescan(path: &Path, text: &str) -> Result<(ScanCounts, String)> {
    let mut counts = ScanCounts::default();
    let mut sanitised = String::with_capacity(text.len());
    for (line_index, raw_line) in text.split('\n').enumerate() {
        let line_number = line_index + 1;
        let at_line =
            |message: String| Error::in_file(path, format!("line {line_number}: {message}"));
        let content = raw_line.split('#').next().unwrap_or("");
        let mut words = content.split_whitespace();
        let keyword = words.next();
        let numbers = |words: std::str::SplitWhitespace, what: &str| {
            words
                .map(|word| {
                    word.parse::<f32>()
                        .map_err(|_| at_line(format!("{what} {word:?} is not a number")))
                })
                .collect::<Result<Vec<f32>>>()
        };
        match keyword {
            Some("v") => {
                let texts: Vec<&str> = words.clone().collect();
                let values = numbers(words, "vertex coordinate")?;
                let position = vertex_position(&texts, &values).map_err(&at_line)?;
                counts.positions += 1;
                // `{:?}` prints the shortest text that parses back to the same f32.
                sanitised += &format!("v {:?} {:?} {:?}", position.x, position.y, position.z);
            }
            Some("vt") => {
                if numbers(words, "texture coordinate")?.is_empty() {
                    return Err(at_line("texture coordinate has no values".into()));
                }
                counts.texcoords += 1;
            }
            Some("vn") => {
                if numbers(words, "normal component")?.len() < 3 {
                    return Err(at_line("normal has fewer than 3 components".into()));
                }
                counts.normals += 1;
            }
            Some(kind @ ("f" | "l")) => {
                let corners: Vec<&str> = words.collect();
                let least = if kind == "f" { 3 } else { 2 };
                if corners.len() < least {
                    let element = if kind == "f" { "face" } else { "line element" };
                    return Err(at_line(format!(
                        "{element} has {} corner(s), needs at least {least} (truncated line?)",
                        corners.len()
                    )));
                }
                let mut positions = Vec::with_capacity(corners.len());
                for corner in corners {
                    positions.push(check_corner(corner, &counts).map_err(&at_line)?);
                }
                if kind == "f" {
                    counts.faces += 1;
                    if positions.len() > 3 {
                        counts.polygon_lines.push(line_number);
                    }
                    sanitised.push('f');
                    for index in positions {
                        sanitised += &format!(" {index}");
                    }
                } else {
                    counts.lines += 1;
                }
            }
            Some("p") => {
                for corner in words {
                    check_corner(corner, &counts).map_err(&at_line)?;
                }
                counts.points += 1;
            }
            Some("o" | "g") => sanitised += content.trim_end(),
            _ => {}
        }
        sanitised.push('\n');
    }
    Ok((counts, sanitised))
}

/// The position of a `v` line from its values: `x y z`, `x y z w` (divided by w)
/// or `x y z r g b` (colour ignored). Coordinates and w must be finite, w ≠ 0.
fn vertex_position(texts: &[&str], values: &[f32]) -> std::result::Result<Vec3, String> {
    if values.len() < 3 {
        return Err(format!(
            "vertex has {} coordinates, expected 3 (truncated line?)",
            values.len()
        ));
    }
    for (text, value) in texts.iter().zip(&values[..3]) {
        if !value.is_finite() {
            return Err(format!("vertex coordinate {text:?} is not finite"));
        }
    }
    let position = Vec3::new(values[0], values[1], values[2]);
    match values.len() {
        3 | 6 => Ok(position),
        4 => {
            let w = values[3];
            let scaled = position / w;
            // An infinite w would send every vertex to the origin: refuse it too.
            if w == 0.0 || !w.is_finite() || !scaled.is_finite() {
                Err(format!(
                    "vertex weight w = {w} gives non-finite coordinates {scaled}"
                ))
            } else {
                Ok(scaled)
            }
        }
        n => Err(format!(
            "vertex has {n} values, expected 3 (x y z), 4 (x y z w) or 6 (x y z r g b)"
        )),
    }
}

/// Check one face corner `v`, `v/vt`, `v//vn` or `v/vt/vn` against the counts so
/// far; returns the absolute 1-based position index.
fn check_corner(corner: &str, counts: &ScanCounts) -> std::result::Result<u64, String> {
    let mut position = 0u64;
    let parts: Vec<&str> = corner.split('/').collect();
    if parts.len() > 3 {
        return Err(format!("face corner {corner:?} has more than 3 indices"));
    }
    let slots = [
        ("vertex", "vertices", counts.positions),
        (
            "texture coordinate",
            "texture coordinates",
            counts.texcoords,
        ),
        ("normal", "normals", counts.normals),
    ];
    for (slot, (part, (kind, kinds, defined))) in parts.iter().zip(slots).enumerate() {
        if part.is_empty() {
            if slot == 0 {
                return Err(format!("face corner {corner:?} has no vertex index"));
            }
            continue;
        }
        let value: i64 = part.parse().map_err(|_| {
            let digits = part.trim_start_matches(['-', '+']);
            if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
                format!("face index {part} overflows")
            } else {
                format!("face index {part:?} is not an integer")
            }
        })?;
        if value == 0 {
            return Err(format!(
                "face index 0 is invalid (OBJ {kind} indices start at 1)"
            ));
        }
        let in_range = if value > 0 {
            value as u64 <= defined as u64
        } else {
            value.unsigned_abs() <= defined as u64
        };
        if !in_range {
            return Err(format!(
                "face index {value} is out of range: {defined} {kinds} defined so far"
            ));
        }
        if slot == 0 {
            // Resolve relative indices: -1 is the last vertex defined so far.
            position = if value > 0 {
                value as u64
            } else {
                defined as u64 + 1 - value.unsigned_abs()
            };
        }
    }
    Ok(position)
}

/// Write `geometry` as OBJ text: triangles as faces; each analytic sphere
/// tessellated as a UV sphere (`rings` × `segments`), said so in a comment.
pub fn write_obj(
    writer: &mut impl Write,
    geometry: &Geometry,
    header: &str,
) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(writer);
    for line in header.lines() {
        writeln!(out, "# {line}")?;
    }
    let mut all = Geometry {
        positions: geometry.positions.clone(),
        triangles: geometry.triangles.clone(),
        spheres: Vec::new(),
    };
    for (j, sphere) in geometry.spheres.iter().enumerate() {
        let mut tessellated = crate::scene::procedural::uv_sphere(sphere.radius, 48, 96);
        for p in &mut tessellated.positions {
            *p += sphere.center;
        }
        writeln!(
            out,
            "# analytic sphere {j} (centre {}, radius {}) tessellated as a 48 x 96 UV sphere",
            sphere.center, sphere.radius
        )?;
        let base = all.positions.len() as u32;
        all.positions.extend(tessellated.positions);
        all.triangles
            .extend(tessellated.triangles.iter().map(|t| t.map(|i| i + base)));
    }
    writeln!(out, "o occluder")?;
    for p in &all.positions {
        // `{:?}` on f32 prints the shortest text that parses back to the same value.
        writeln!(out, "v {:?} {:?} {:?}", p.x, p.y, p.z)?;
    }
    for [a, b, c] in &all.triangles {
        writeln!(out, "f {} {} {}", a + 1, b + 1, c + 1)?;
    }
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Mesh> {
        parse_obj(Path::new("test.obj"), text.as_bytes())
    }

    #[test]
    fn concave_polygon_is_ear_clipped_not_fanned() {
        // An arrow-head quad: a fan from corner 0 would cover the notch at corner 2.
        let corners = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(0.0, 0.5, 0.0),
            Vec3::new(-2.0, 1.0, 0.0),
        ];
        let triangles = triangulate_polygon(&corners);
        assert_eq!(triangles.len(), 2);
        let area: f32 = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| corners[i]);
                0.5 * (b - a).cross(c - a).z
            })
            .sum();
        // Shoelace area of the polygon, and every triangle wound like it (area > 0).
        assert!((area - 1.0).abs() < 1e-6, "area {area}");
        for t in &triangles {
            let [a, b, c] = t.map(|i| corners[i]);
            assert!((b - a).cross(c - a).z > 0.0);
        }
    }

    #[test]
    fn hexagon_becomes_four_triangles_covering_its_area() {
        let corners: Vec<Vec3> = (0..6)
            .map(|k| {
                let angle = k as f32 * std::f32::consts::TAU / 6.0;
                Vec3::new(angle.cos(), angle.sin(), 3.0)
            })
            .collect();
        let triangles = triangulate_polygon(&corners);
        assert_eq!(triangles.len(), 4);
        let area: f32 = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| corners[i]);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        assert!((area - 1.5 * 3f32.sqrt()).abs() < 1e-5);
    }

    #[test]
    fn negative_indices_resolve_against_vertices_so_far() {
        let mesh = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 0 0 1\nf 1 2 -1\n").unwrap();
        assert_eq!(mesh.triangles.len(), 2);
        assert_eq!(mesh.triangle_vertex(1, 2), Vec3::Z);
    }

    #[test]
    fn index_errors_name_the_line() {
        let message = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n")
            .unwrap_err()
            .to_string();
        assert!(message.contains("test.obj: line 4:"), "{message}");
        assert!(message.contains("out of range"), "{message}");
    }

    #[test]
    fn an_infinite_or_zero_weight_is_refused_naming_the_line() {
        for w in ["inf", "-inf", "0", "1e-45"] {
            let text = format!("v 0 0 0\nv 1 0 0 {w}\nv 0 1 0\nf 1 2 3\n");
            let message = parse(&text).unwrap_err().to_string();
            assert!(message.contains("test.obj: line 2:"), "w = {w}: {message}");
        }
        // A finite weight divides the coordinates out.
        let mesh = parse("v 0 0 0\nv 2 0 0 2\nv 0 1 0\nf 1 2 3\n").unwrap();
        assert_eq!(mesh.positions[1], Vec3::X);
    }

    #[test]
    fn hostile_polygons_stop_at_the_work_limit_naming_the_line() {
        // A comb: teeth every other corner, so half the corners are reflex and
        // every ear test sees many of them; enough faces to exhaust the budget.
        let teeth = 3000;
        let mut text = String::new();
        for k in 0..teeth {
            let x = k as f32;
            text += &format!("v {x} 0 0\nv {} 10 0\n", x + 0.5);
        }
        text += &format!("v {} -1 0\nv 0 -1 0\n", teeth);
        let corners = 2 * teeth + 2;
        let face: String = (1..=corners).map(|i| format!(" {i}")).collect();
        for _ in 0..200 {
            text += &format!("f{face}\n");
        }
        // The budget counts ear tests, not time: it must stop the file at a
        // face before its last (each face alone fits within the budget, all
        // of them do not), naming that face's line.
        let message = parse(&text).unwrap_err().to_string();
        assert!(message.contains("ear tests"), "{message}");
        let line: usize = message
            .split("line ")
            .nth(1)
            .unwrap()
            .split(':')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(line > corners + 1 && line < corners + 200, "{message}");
    }

    impl Mesh {
        fn triangle_vertex(&self, triangle: usize, corner: usize) -> Vec3 {
            self.positions[self.triangles[triangle][corner] as usize]
        }
    }
}
