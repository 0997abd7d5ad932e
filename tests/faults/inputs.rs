//! Hostile inputs (issue 23): archives with duplicate header keys, scene files
//! that name devices, FIFOs and huge files, datasets made for another scene,
//! counts no machine can hold and datasets no disk can.

use super::bounded::{assert_input_error, rayvis_bounded, run_bounded};
use super::repository;
use std::path::Path;
use std::time::Duration;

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

/// Counts no run can hold: an input error naming the option and its limit,
/// before any work, where they used to abort (`--hidden`, `--rays`), run on
/// (`--batch` larger than any epoch, a render of 2⁴⁶ samples) or spend minutes
/// starting 65 535 threads.
#[test]
fn unbounded_counts_are_input_errors_naming_the_limit() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let sphere = repository().join("scenes/sphere.toml");
    let sphere = sphere.to_str().unwrap();
    let model = root.join("model.safetensors");
    super::outputs::write_sphere_model(&model);
    let train = |extra: &[&'static str]| {
        let mut arguments = vec!["train", sphere, "-o", "run", "--epochs", "1"];
        arguments.extend_from_slice(&["--train-samples", "100", "--val-samples", "10"]);
        arguments.extend_from_slice(extra);
        arguments
    };
    let cases: [(&str, Vec<&str>, &[&str]); 6] = [
        (
            "--hidden",
            train(&["--hidden", "1000000,1000000"]),
            &["--hidden", "parameters"],
        ),
        (
            "--batch",
            train(&["--batch", "100000000000"]),
            &["--batch", "1048576"],
        ),
        (
            "--threads",
            vec![
                "sample",
                sphere,
                "-n",
                "1000",
                "-o",
                "t.npz",
                "--threads",
                "65535",
            ],
            &["--threads", "1024"],
        ),
        (
            "--rays",
            vec![
                "eval",
                sphere,
                "--model",
                "model.safetensors",
                "-o",
                "ev",
                "--rays",
                "100000000000000",
            ],
            &["--rays", "limit"],
        ),
        (
            "render size × spp",
            vec![
                "render", sphere, "-o", "big.exr", "--width", "8192", "--height", "8192", "--spp",
                "1048576",
            ],
            &["--spp", "samples"],
        ),
        (
            "render --threads",
            vec!["render", sphere, "-o", "r.exr", "--threads", "65535"],
            &["--threads", "1024"],
        ),
    ];
    for (what, arguments, words) in cases {
        let ended = rayvis_bounded(root, &arguments, 20);
        assert_input_error(&ended, words, what);
        assert!(
            ended.took < Duration::from_secs(10),
            "{what}: {:?}",
            ended.took
        );
    }
    assert!(!root.join("run").join("best.safetensors").exists());
}

/// `sample` into a file system without room for the dataset (a 16 MB tmpfs,
/// where the test may mount one): an input error before any work naming the
/// space needed and free, where the run used to fail at the end with a full disk.
#[test]
fn sample_checks_free_space_before_a_run_that_cannot_fit() {
    let Some(disk) = super::SmallDisk::mount(16) else {
        eprintln!("no tmpfs could be mounted here: the free-space case was not run");
        return;
    };
    let bunny = repository().join("scenes/bunny.toml");
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_rayvis"));
    command.current_dir(disk.0.path()).args([
        "sample",
        bunny.to_str().unwrap(),
        "-n",
        "2000000",
        "-o",
        "out.npz",
        "--no-reference",
    ]);
    let ended = run_bounded(&mut command, Duration::from_secs(60));
    assert_input_error(&ended, &["out.npz", "free", "MB"], "16 MB disk");
    assert!(ended.took < Duration::from_secs(5), "{:?}", ended.took);
    assert_eq!(std::fs::read_dir(disk.0.path()).unwrap().count(), 0);
}
