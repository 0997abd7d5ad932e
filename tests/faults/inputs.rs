//! Hostile inputs (issue 23): archives with duplicate header keys, scene files
//! that name devices, FIFOs and huge files, datasets made for another scene.

use super::bounded::{assert_input_error, rayvis_bounded};
use super::repository;
use std::path::Path;

/// A stored `.npz` of `members` (name, `.npy` header dictionary, data).
pub fn npz_with_headers(members: &[(&str, &str, &[u8])]) -> Vec<u8> {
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

/// The archive: `x.npy` names `shape` twice, the first true (2 rows of
/// 6 floats, the bytes that follow), the second 10¹² rows.
pub fn duplicate_shape_npz() -> Vec<u8> {
    npz_with_headers(&[
        (
            "x.npy",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 6), 'shape': (1000000000000, 6), }",
            &[0; 48],
        ),
        (
            "y.npy",
            "{'descr': '|u1', 'fortran_order': False, 'shape': (2,), }",
            &[0, 1],
        ),
    ])
}

/// `.npz` headers that name a key twice: an input error naming the key, where
/// the size check used to read the first `shape` and the decoder the last (an
/// abort on its size, exit 134).
#[test]
fn an_npz_header_with_a_duplicate_key_is_refused() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    std::fs::write(root.join("dup.npz"), duplicate_shape_npz()).unwrap();
    let scene = repository().join("scenes/sphere.toml");
    let arguments = [
        "train",
        scene.to_str().unwrap(),
        "--data",
        "dup.npz",
        "--val",
        "dup.npz",
        "-o",
        "run",
        "--threads",
        "1",
    ];
    let ended = rayvis_bounded(root, &arguments, 60);
    assert_input_error(&ended, &["dup.npz", "shape", "twice"], "train --data");
    let bytes = duplicate_shape_npz();
    let error =
        rayvis::train::data::read_npz_from(Path::new("dup.npz"), std::io::Cursor::new(&bytes))
            .unwrap_err();
    assert!(error.to_string().contains("twice"), "{error}");
}

/// A scene file `scene.toml` in `directory` whose occluder is `mesh`.
fn scene_with_mesh(directory: &Path, mesh: &Path) -> String {
    let bunny = std::fs::read_to_string(repository().join("scenes/bunny.toml")).unwrap();
    let text = bunny.replace(
        "mesh = \"bunny.obj\"",
        &format!("mesh = {:?}", mesh.to_str().unwrap()),
    );
    assert_ne!(text, bunny);
    std::fs::write(directory.join("scene.toml"), text).unwrap();
    "scene.toml".into()
}

/// Make a FIFO at `path`.
pub fn make_fifo(path: &Path) {
    let name = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo on a NUL-terminated path the test owns.
    assert_eq!(unsafe { libc::mkfifo(name.as_ptr(), 0o644) }, 0);
}

/// Scene and mesh paths that are devices, FIFOs or huge files: an input error
/// naming the file in time, where `/dev/zero` was read until memory ran out and
/// a FIFO was waited on for good.
#[test]
fn scene_and_mesh_paths_must_be_bounded_regular_files() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    make_fifo(&root.join("mesh.fifo"));
    make_fifo(&root.join("scene.fifo"));
    // A sparse OBJ just over the cap (no disk blocks behind it).
    let huge = std::fs::File::create(root.join("huge.obj")).unwrap();
    huge.set_len(rayvis::support::input::MESH_FILE_LIMIT + 1)
        .unwrap();
    let cases: [(&str, &Path, &[&str]); 3] = [
        (
            "/dev/zero",
            Path::new("/dev/zero"),
            &["/dev/zero", "regular file"],
        ),
        (
            "a FIFO",
            &root.join("mesh.fifo"),
            &["mesh.fifo", "regular file"],
        ),
        ("a huge file", &root.join("huge.obj"), &["huge.obj", "GiB"]),
    ];
    for (what, mesh, words) in cases {
        let scene = scene_with_mesh(root, mesh);
        let ended = rayvis_bounded(root, &["info", &scene], 30);
        assert_input_error(&ended, words, what);
    }
    let ended = rayvis_bounded(root, &["info", "scene.fifo"], 30);
    assert_input_error(&ended, &["scene.fifo", "regular file"], "a FIFO scene");
}

/// `train --data/--val` with a dataset sampled for another scene (its metadata
/// names the scene): refused unless `--force`, which warns and trains.
#[test]
fn a_dataset_made_for_another_scene_is_refused_without_force() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let bunny = repository().join("scenes/bunny.toml");
    let sphere = repository().join("scenes/sphere.toml");
    let sample = [
        "sample",
        bunny.to_str().unwrap(),
        "-n",
        "2000",
        "-o",
        "bunny.npz",
        "--no-reference",
        "--threads",
        "1",
    ];
    let ended = rayvis_bounded(root, &sample, 120);
    assert_eq!(ended.code, Some(0), "{}", ended.stderr);
    let train = |run: &str, force: bool| {
        let mut arguments = vec![
            "train",
            sphere.to_str().unwrap(),
            "--data",
            "bunny.npz",
            "--val",
            "bunny.npz",
            "--epochs",
            "1",
            "--threads",
            "1",
            "-o",
        ];
        arguments.push(run);
        if force {
            arguments.push("--force");
        }
        rayvis_bounded(root, &arguments, 120)
    };
    let refused = train("run", false);
    assert_input_error(
        &refused,
        &["bunny.npz", "bunny", "--force"],
        "without --force",
    );
    assert!(!root.join("run/best.safetensors").exists());
    let forced = train("forced", true);
    assert_eq!(forced.code, Some(0), "{}", forced.stderr);
    assert!(forced.stderr.contains("warning"), "{}", forced.stderr);
}
