//! Fuzzing the four readers of outside data, on stable Rust with proptest: OBJ
//! meshes ([`mesh::parse_obj`]), TOML scenes ([`format::scene_from_toml_str`]),
//! `.npz` datasets ([`data::read_npz_from`]) and `.safetensors` models
//! ([`file::parse`]).
//!
//! Each case is arbitrary bytes, or a seed file of that kind changed by a
//! sequence of structure-aware mutations (lines deleted, duplicated or swapped,
//! numbers replaced by edge values, `.npy` shapes and dtypes and safetensors
//! header fields rewritten, then byte flips, truncations and insertions). The
//! seeds include hostile files found by reading the code (issue 23): models
//! with grid encodings (whose metadata can ask for a 16 GiB table),
//! archives whose `.npy` headers name a key twice, and scenes whose mesh is a
//! device or a FIFO. The contract: every case is answered with a result or an error, never a panic,
//! within one second. The default suite runs 20 000 cases (5 000 a reader); for a
//! longer run, `RAYVIS_FUZZ_CASES=200000 cargo test --test fuzz -- --ignored`
//! runs that many per reader (the test profile is optimised).

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use rayvis::nn::file;
use rayvis::scene::{format, mesh};
use rayvis::train::data;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The longest a reader may take for one input.
const CASE_LIMIT: Duration = Duration::from_secs(1);

fn repository() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Values that break parsers: edges of the number types, non-finite floats,
/// absurd counts.
const EDGE_NUMBERS: [&str; 18] = [
    "0",
    "-0",
    "1",
    "-1",
    "nan",
    "inf",
    "-inf",
    "1e39",
    "-1e39",
    "1e-45",
    "3.4e38",
    "4294967295",
    "4294967296",
    "18446744073709551616",
    "-9223372036854775809",
    "1e308",
    "99999999",
    "0x10",
];

/// One change to a file.
#[derive(Clone, Debug)]
enum Mutation {
    /// Replace the `k`-th number-like token (mod their count) by an edge value.
    Number {
        k: usize,
        value: usize,
    },
    /// Delete, duplicate or swap lines (`k`, `l` mod the line count).
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    /// Flip one bit at `at` (mod the length).
    FlipBit {
        at: usize,
        bit: u8,
    },
    /// Overwrite a byte with a value.
    SetByte {
        at: usize,
        value: u8,
    },
    /// Cut the file at `at` (mod the length + 1).
    Truncate(usize),
    /// Insert bytes at `at`.
    Insert {
        at: usize,
        bytes: Vec<u8>,
    },
    /// Copy a range `[at, at + len)` to `to`.
    Repeat {
        at: usize,
        len: usize,
        to: usize,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), 0..EDGE_NUMBERS.len()).prop_map(|(k, value)| Mutation::Number { k, value }),
        1 => any::<usize>().prop_map(Mutation::DeleteLine),
        1 => any::<usize>().prop_map(Mutation::DuplicateLine),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(k, l)| Mutation::SwapLines(k, l)),
        2 => (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Mutation::FlipBit { at, bit }),
        2 => (any::<usize>(), prop_oneof![Just(0u8), Just(0xFF), Just(0x7F), Just(0x80), Just(b'9'), any::<u8>()])
            .prop_map(|(at, value)| Mutation::SetByte { at, value }),
        1 => any::<usize>().prop_map(Mutation::Truncate),
        1 => (any::<usize>(), proptest::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(at, bytes)| Mutation::Insert { at, bytes }),
        1 => (any::<usize>(), 1usize..64, any::<usize>()).prop_map(|(at, len, to)| Mutation::Repeat { at, len, to }),
    ]
}

/// Byte ranges of number-like tokens (digits with signs, dots, exponents).
fn number_tokens(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit() {
            let start = if i > 0 && bytes[i - 1] == b'-' {
                i - 1
            } else {
                i
            };
            let mut end = i;
            while end < bytes.len()
                && (bytes[end].is_ascii_digit() || b".eE+-".contains(&bytes[end]))
            {
                end += 1;
            }
            tokens.push((start, end));
            i = end;
        } else {
            i += 1;
        }
    }
    tokens
}

/// Line ranges (without the newline).
fn lines(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut ranges = Vec::new();
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'\n' {
            ranges.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < bytes.len() {
        ranges.push((start, bytes.len()));
    }
    ranges
}

fn apply(bytes: &mut Vec<u8>, change: &Mutation) {
    let len = bytes.len();
    match change {
        Mutation::Number { k, value } => {
            let tokens = number_tokens(bytes);
            if !tokens.is_empty() {
                let (start, end) = tokens[k % tokens.len()];
                bytes.splice(start..end, EDGE_NUMBERS[*value].bytes());
            }
        }
        Mutation::DeleteLine(k) | Mutation::DuplicateLine(k) => {
            let all = lines(bytes);
            if !all.is_empty() {
                let (start, end) = all[k % all.len()];
                if matches!(change, Mutation::DeleteLine(_)) {
                    bytes.drain(start..end);
                } else {
                    let copy = bytes[start..end].to_vec();
                    bytes.splice(end..end, copy);
                }
            }
        }
        Mutation::SwapLines(k, l) => {
            let all = lines(bytes);
            if all.len() >= 2 {
                let (a, b) = (all[k % all.len()], all[l % all.len()]);
                let (first, second) = if a.0 <= b.0 { (a, b) } else { (b, a) };
                if first != second {
                    let one = bytes[first.0..first.1].to_vec();
                    let two = bytes[second.0..second.1].to_vec();
                    bytes.splice(second.0..second.1, one);
                    bytes.splice(first.0..first.1, two);
                }
            }
        }
        Mutation::FlipBit { at, bit } if len > 0 => bytes[at % len] ^= 1 << bit,
        Mutation::SetByte { at, value } if len > 0 => bytes[at % len] = *value,
        Mutation::Truncate(at) => bytes.truncate(at % (len + 1)),
        Mutation::Insert { at, bytes: new } => {
            let at = at % (len + 1);
            bytes.splice(at..at, new.iter().copied());
        }
        Mutation::Repeat { at, len: count, to } if len > 0 => {
            let start = at % len;
            let end = (start + count).min(len);
            let copy = bytes[start..end].to_vec();
            let to = to % (len + 1);
            bytes.splice(to..to, copy);
        }
        _ => {}
    }
}

/// A case: arbitrary bytes, or seed `k` (mod the seeds) with mutations.
fn case(seeds: usize) -> impl Strategy<Value = (Option<usize>, Vec<u8>, Vec<Mutation>)> {
    prop_oneof![
        1 => proptest::collection::vec(any::<u8>(), 0..512).prop_map(|bytes| (None, bytes, Vec::new())),
        6 => (0..seeds, proptest::collection::vec(mutation(), 1..4)).prop_map(|(k, m)| (Some(k), Vec::new(), m)),
    ]
}

/// Run `cases` cases of `reader` over mutations of `seeds`; returns the number of
/// cases run and how many were answered with a result (the rest were errors).
fn fuzz(name: &str, seeds: &[Vec<u8>], cases: u32, reader: impl Fn(&[u8]) -> bool) -> (u32, u32) {
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        ..Config::default()
    });
    let accepted = std::cell::Cell::new(0u32);
    let slowest = std::cell::Cell::new(Duration::ZERO);
    let result = runner.run(&case(seeds.len()), |(seed, raw, mutations)| {
        let mut bytes = match seed {
            Some(k) => seeds[k].clone(),
            None => raw,
        };
        for change in &mutations {
            apply(&mut bytes, change);
        }
        let started = Instant::now();
        let ok = reader(&bytes);
        let took = started.elapsed();
        slowest.set(slowest.get().max(took));
        prop_assert!(took < CASE_LIMIT, "{name}: {took:?} for one input");
        accepted.set(accepted.get() + ok as u32);
        Ok(())
    });
    if let Err(failure) = result {
        panic!("{name}: {failure}");
    }
    eprintln!(
        "{name}: {cases} inputs fuzzed, {} read, {} refused with an error, 0 panics, slowest {:?}",
        accepted.get(),
        cases - accepted.get(),
        slowest.get()
    );
    (cases, accepted.get())
}

/// Cases per reader: the default suite's, or `RAYVIS_FUZZ_CASES`.
fn cases(default: u32) -> u32 {
    std::env::var("RAYVIS_FUZZ_CASES")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(default)
}

fn obj_seeds() -> Vec<Vec<u8>> {
    // Sorted: the same seed numbers on every machine.
    let mut paths: Vec<PathBuf> = std::fs::read_dir(repository().join("tests/data/meshes"))
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .collect();
    paths.sort();
    let mut seeds: Vec<Vec<u8>> = paths.iter().map(|p| std::fs::read(p).unwrap()).collect();
    seeds.push(
        b"v 0 0 0\nv 1 0 0 1\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2//1 3 -1\nl 1 2\np 3\n"
            .to_vec(),
    );
    // Valid meshes with polygons (star-shaped, concave) and groups, so that
    // mutations reach the triangulation and the merge of objects.
    for corners in [5usize, 12, 40] {
        let mut text = String::from("o star\n");
        for k in 0..corners {
            let angle = k as f32 * std::f32::consts::TAU / corners as f32;
            let radius = if k % 2 == 0 { 1.0 } else { 0.4 };
            text += &format!("v {} {} 0.5\n", radius * angle.cos(), radius * angle.sin());
        }
        text += "f";
        for k in 1..=corners {
            text += &format!(" {k}");
        }
        text += "\ng quad\nv 0 0 0\nv 1 0 0\nv 1 1 1\nv 0 1 1\nf -4 -3 -2 -1\n";
        seeds.push(text.into_bytes());
    }
    seeds
}

/// The shipped scenes, and the bunny with its mesh replaced by devices and by
/// `fifo` (a FIFO nobody writes to: opening it for reading would wait).
fn toml_seeds(fifo: &Path) -> Vec<Vec<u8>> {
    let scenes = ["sphere.toml", "cube.toml", "torus.toml", "bunny_soft.toml"];
    let mut seeds: Vec<Vec<u8>> = scenes
        .iter()
        .map(|name| std::fs::read(repository().join("scenes").join(name)).unwrap())
        .collect();
    let bunny = std::fs::read_to_string(repository().join("scenes/bunny.toml")).unwrap();
    for mesh in [
        "/dev/zero",
        "/dev/urandom",
        "/dev/stdin",
        fifo.to_str().unwrap(),
    ] {
        let text = bunny.replace("mesh = \"bunny.obj\"", &format!("mesh = {mesh:?}"));
        assert_ne!(text, bunny);
        seeds.push(text.into_bytes());
    }
    seeds
}

/// A temporary folder holding the FIFO `mesh.fifo`, for [`toml_seeds`].
fn fifo_folder() -> (tempfile::TempDir, PathBuf) {
    let directory = tempfile::tempdir().unwrap();
    let fifo = directory.path().join("mesh.fifo");
    let name = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo on a NUL-terminated path this test owns.
    assert_eq!(unsafe { libc::mkfifo(name.as_ptr(), 0o644) }, 0);
    (directory, fifo)
}

fn npz_seeds() -> Vec<Vec<u8>> {
    let mut seeds = Vec::new();
    for rows in [1usize, 5, 64] {
        let mut writer = ndarray_npy::NpzWriter::new(std::io::Cursor::new(Vec::new()));
        let x =
            ndarray::Array2::<f32>::from_shape_fn((rows, 6), |(i, j)| (i * 6 + j) as f32 * 0.25);
        let y = ndarray::Array1::<u8>::from_shape_fn(rows, |i| (i % 2) as u8);
        writer.add_array("x", &x).unwrap();
        writer.add_array("y", &y).unwrap();
        seeds.push(writer.finish().unwrap().into_inner());
    }
    // Headers that name a key twice: equal values, and a second shape of 10¹²
    // rows over the bytes of 2.
    let header = |shape: &str| {
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': (2, 6), 'shape': {shape}, }}")
    };
    for shape in ["(2, 6)", "(1000000000000, 6)"] {
        seeds.push(npz_of(&[
            ("x.npy", &header(shape), &[0; 48]),
            (
                "y.npy",
                "{'descr': '|u1', 'fortran_order': False, 'shape': (2,), }",
                &[0, 1],
            ),
        ]));
    }
    seeds
}

/// A stored `.npz` of `members` (name, `.npy` header dictionary, data).
fn npz_of(members: &[(&str, &str, &[u8])]) -> Vec<u8> {
    let mut archive = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let stored =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, dictionary, data) in members {
        let mut header = dictionary.to_string();
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(data);
        archive.start_file(*name, stored).unwrap();
        std::io::Write::write_all(&mut archive, &bytes).unwrap();
    }
    archive.finish().unwrap().into_inner()
}

fn safetensors_seeds() -> Vec<Vec<u8>> {
    use rayvis::nn::adam::{Adam, AdamConfig};
    use rayvis::nn::encoding::{Encoding, EncodingSpec, GridSpec};
    use rayvis::nn::network::Network;
    use rayvis::nn::spec::Architecture;
    let directory = tempfile::tempdir().unwrap();
    let mut seeds = Vec::new();
    // A grid of 2 levels × 2 features at 2 points over the chord, 2⁴ entries a level.
    let grid = EncodingSpec {
        base: Encoding::Chord,
        fourier_octaves: 0,
        grid: Some(GridSpec {
            levels: 2,
            features: 2,
            base_resolution: 2,
            growth: 1.5,
            log2_table: 4,
            points: 2,
        }),
        sphere_radius: 1.0,
    };
    let shapes = [
        (vec![4], true, EncodingSpec::from(Encoding::Raw)),
        (vec![3, 5], false, EncodingSpec::from(Encoding::Raw)),
        (vec![4], true, grid),
    ];
    for (hidden, batch_norm, encoding) in shapes {
        let architecture = Architecture {
            input: encoding.input_size(),
            hidden,
            batch_norm,
        };
        let network = Network::new(architecture.clone(), encoding, 1).unwrap();
        let metadata = file::ModelMetadata {
            architecture,
            encoding: network.encoding,
            scene_hash: "h".into(),
            scene_name: "s".into(),
            normalisation: None,
            sampling: None,
            epoch: 1,
            validation_accuracy: Some(0.5),
            ..file::ModelMetadata::untrained(&network)
        };
        let model = directory.path().join("model.safetensors");
        file::write(&model, &network, &metadata, &[], &[]).unwrap();
        seeds.push(std::fs::read(&model).unwrap());
        let adam = Adam::new(AdamConfig::default(), network.parameters.len());
        let record = rayvis::train::checkpoint::CheckpointRecord {
            epoch: 1,
            step: 3,
            adam: AdamConfig::default(),
            best_epoch: 1,
            history: Vec::new(),
            fingerprint: serde_json::json!({"seed": 0}),
        };
        let checkpoint = directory.path().join("checkpoint.safetensors");
        rayvis::train::checkpoint::save(&checkpoint, &network, &adam, &record, &metadata).unwrap();
        seeds.push(std::fs::read(&checkpoint).unwrap());
    }
    // The grid model asking for 2²⁶ entries a level at base resolution 4096
    // (every level hashed), and its checkpoint: 2 × 2 × 2²⁶ floats (1 GiB)
    // declared in a few kilobytes.
    let grids: Vec<Vec<u8>> = seeds[4..6].to_vec();
    for seed in &grids {
        seeds.push(with_metadata(seed, |metadata| {
            let mut encoding: serde_json::Value =
                serde_json::from_str(metadata["encoding"].as_str().unwrap()).unwrap();
            encoding["grid"]["log2_table"] = 26.into();
            encoding["grid"]["base_resolution"] = 4096.into();
            metadata["encoding"] = encoding.to_string().into();
            // Without its checksum, so that the checkpoint reaches the size check.
            metadata.as_object_mut().unwrap().remove("content_blake3");
        }));
    }
    seeds
}

/// `bytes` (a safetensors file) with its `__metadata__` changed by `change`
/// and the header's length prefix fixed.
fn with_metadata(bytes: &[u8], change: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let length = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + length]).unwrap();
    change(&mut header["__metadata__"]);
    let mut text = serde_json::to_vec(&header).unwrap();
    text.resize(text.len().next_multiple_of(8), b' ');
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + length..]);
    out
}

fn read_obj(bytes: &[u8]) -> bool {
    mesh::parse_obj(Path::new("fuzz.obj"), bytes).is_ok()
}

fn read_toml(bytes: &[u8]) -> bool {
    // Scenes decode their text as the loader does; mesh paths resolve in scenes/.
    let Ok(text) = mesh::decode_text(Path::new("fuzz.toml"), bytes) else {
        return false;
    };
    format::scene_from_toml_str("fuzz.toml", text, &repository().join("scenes")).is_ok()
}

fn read_npz(bytes: &[u8]) -> bool {
    data::read_npz_from(Path::new("fuzz.npz"), std::io::Cursor::new(bytes)).is_ok()
}

fn read_safetensors(bytes: &[u8]) -> bool {
    // A model file, then the same bytes as a checkpoint.
    let model = file::parse(Path::new("fuzz.safetensors"), bytes).is_ok();
    model && rayvis::train::checkpoint::parse(Path::new("fuzz.safetensors"), bytes).is_ok()
}

#[test]
fn obj_reader_answers_every_input() {
    let (cases, _) = fuzz("OBJ", &obj_seeds(), cases(5000), read_obj);
    assert!(cases >= 5000);
}

#[test]
fn toml_reader_answers_every_input() {
    let (_folder, fifo) = fifo_folder();
    fuzz("TOML", &toml_seeds(&fifo), cases(5000), read_toml);
    // The device and FIFO scenes themselves: refused, in time.
    for seed in &toml_seeds(&fifo)[4..] {
        let started = Instant::now();
        assert!(!read_toml(seed));
        assert!(started.elapsed() < CASE_LIMIT);
    }
}

#[test]
fn npz_reader_answers_every_input() {
    let (_, read) = fuzz(".npz", &npz_seeds(), cases(5000), read_npz);
    // The valid seeds read (mutations that keep a file valid exist); those
    // naming a key twice do not.
    let seeds = npz_seeds();
    assert!(seeds[..3].iter().all(|seed| read_npz(seed)));
    assert!(seeds[3..].iter().all(|seed| !read_npz(seed)));
    let _ = read;
}

#[test]
fn safetensors_reader_answers_every_input() {
    fuzz(
        ".safetensors",
        &safetensors_seeds(),
        cases(5000),
        read_safetensors,
    );
    // The checkpoints read, grid ones included; the grid bombs do not.
    let seeds = safetensors_seeds();
    assert!(seeds[..6]
        .iter()
        .skip(1)
        .step_by(2)
        .all(|seed| read_safetensors(seed)));
    assert!(seeds[6..].iter().all(|seed| !read_safetensors(seed)));
}

/// The longer run: `RAYVIS_FUZZ_CASES=200000 cargo test --test fuzz -- --ignored`
/// (200 000 cases a reader, also when the variable is unset).
#[test]
#[ignore = "long fuzz run; see the module docs for the command"]
fn long_fuzz_run() {
    let n = cases(200_000);
    let (_folder, fifo) = fifo_folder();
    fuzz("OBJ (long)", &obj_seeds(), n, read_obj);
    fuzz("TOML (long)", &toml_seeds(&fifo), n, read_toml);
    fuzz(".npz (long)", &npz_seeds(), n, read_npz);
    fuzz(
        ".safetensors (long)",
        &safetensors_seeds(),
        n,
        read_safetensors,
    );
}

/// Headers that declare more data than the file holds are refused before any
/// allocation of that size (ndarray-npy and the network would otherwise reserve
/// what the header asks for, and a forged count aborts the process).
#[test]
fn forged_sizes_are_refused_without_allocating_them() {
    // A well-formed archive (right sizes and CRCs) whose `x.npy` header claims
    // 10^12 rows of 6 floats over 48 bytes of data.
    let npy = |descr: &str, shape: &str, data: &[u8]| {
        let mut header =
            format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(data);
        bytes
    };
    let mut archive = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let stored =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in [
        ("x.npy", npy("<f4", "(1000000000000, 6)", &[0; 48])),
        ("y.npy", npy("|u1", "(2,)", &[0, 1])),
    ] {
        archive.start_file(name, stored).unwrap();
        std::io::Write::write_all(&mut archive, &bytes).unwrap();
    }
    let npz = archive.finish().unwrap().into_inner();
    let error =
        data::read_npz_from(Path::new("forged.npz"), std::io::Cursor::new(&npz)).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("asks for 6000000000000 elements"),
        "{error}"
    );
    // A model whose architecture asks for 10^6 × 10^6 weights; the header grows
    // by 14 bytes, and its length prefix is fixed so that only that is wrong.
    let mut model = safetensors_seeds()[0].clone();
    let (old, new) = (br#"\"hidden\":[4]"#, br#"\"hidden\":[1000000,1000000]"#);
    let at = model.windows(old.len()).position(|w| w == old).unwrap();
    model.splice(at..at + old.len(), new.iter().copied());
    let grown = (new.len() - old.len()) as u64;
    let length = u64::from_le_bytes(model[..8].try_into().unwrap()) + grown;
    model[..8].copy_from_slice(&length.to_le_bytes());
    let error = file::parse(Path::new("forged.safetensors"), &model).unwrap_err();
    assert!(error.to_string().contains("parameters"), "{error}");
}
