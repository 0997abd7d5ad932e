//! Resuming from damaged checkpoints (issue 23): the newest intact checkpoint
//! is the one resumed from, and the result is the uninterrupted run's.

use super::{assert_same_run, rayvis_in, repository, stderr, train_arguments};

/// A finished 3-epoch run whose newest checkpoint is cut short and whose
/// second has one flipped bit: `--resume` goes on from epoch 1 (saying which
/// files it passed over and why) and ends with the uninterrupted run's model,
/// checkpoints and metrics, where it used to stop at the damaged file.
#[test]
fn resume_falls_back_to_the_newest_intact_checkpoint() {
    let directory = tempfile::tempdir().unwrap();
    let root = directory.path();
    let scene = repository().join("scenes/sphere.toml");
    let scene = scene.to_str().unwrap();
    for run in ["reference", "run"] {
        let output = rayvis_in(root, &train_arguments(scene, "3", &["-o", run]));
        assert!(output.status.success(), "{}", stderr(&output));
    }
    let checkpoints = root.join("run/checkpoints");
    let third = checkpoints.join("epoch-003.safetensors");
    let bytes = std::fs::read(&third).unwrap();
    std::fs::write(&third, &bytes[..bytes.len() / 2]).unwrap();
    let second = checkpoints.join("epoch-002.safetensors");
    let mut bytes = std::fs::read(&second).unwrap();
    let last = bytes.len() - 5;
    bytes[last] ^= 0x04;
    std::fs::write(&second, &bytes).unwrap();
    let output = rayvis_in(root, &train_arguments(scene, "3", &["--resume", "run"]));
    let message = stderr(&output);
    assert!(output.status.success(), "{message}");
    assert!(
        message.contains("epoch-003.safetensors")
            && message.contains("epoch-002.safetensors")
            && message.contains("checksum")
            && message.contains("epoch-001.safetensors"),
        "{message}"
    );
    assert_same_run(&root.join("reference"), &root.join("run"), 3, "resumed");
}
