"""The package across processes and signals: errors, scenes and models pickle
and come back from worker processes as themselves; Ctrl-C interrupts a long
call within one chunk; a fork child works while another thread of its parent
had a call in flight."""

from __future__ import annotations

import multiprocessing
import pickle
import subprocess
import sys
import textwrap
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from conftest import BUNNY, CUBE, ROOT, SPHERE

import rayvis


def test_errors_scenes_and_models_pickle(trained_model):
    error = rayvis.RayvisError("scenes/x.toml: no such file")
    assert rayvis.RayvisError.__module__ == "rayvis"
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is rayvis.RayvisError and str(back) == str(error)
    scene = rayvis.load_scene(CUBE, light_pos=(0.5, -1.0, 3.0), light_radius=0.25)
    copy = pickle.loads(pickle.dumps(scene))
    assert copy.path == str(CUBE) and copy.name == scene.name
    assert np.array_equal(copy.sample(1000, seed=4)[0], scene.sample(1000, seed=4)[0])
    # The overrides travel too: the light moved in both.
    assert np.array_equal(copy.render(spp=1, seed=2), scene.render(spp=1, seed=2))
    assert not np.array_equal(rayvis.load_scene(CUBE).render(spp=1, seed=2), scene.render(spp=1, seed=2))
    model = rayvis.Model.load(trained_model)
    copy = pickle.loads(pickle.dumps(model))
    x, _ = rayvis.load_scene(SPHERE).sample(512, seed=1)
    assert copy.path == model.path and np.array_equal(copy.logits(x), model.logits(x))


@pytest.mark.parametrize("start_method", ["spawn", "fork"])
def test_worker_processes_return_errors_and_scenes_as_themselves(tmp_path, start_method):
    context = multiprocessing.get_context(start_method)
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        with pytest.raises(rayvis.RayvisError) as caught:
            pool.submit(rayvis.load_scene, tmp_path / "missing.toml").result(timeout=120)
        assert "missing.toml" in str(caught.value)
        scene = pool.submit(rayvis.load_scene, CUBE).result(timeout=120)
    assert isinstance(scene, rayvis.Scene) and scene.triangles == 12


def run_script(source: str, *arguments: str, timeout: float = 180) -> str:
    run = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(source), *arguments],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    return run.stdout


INTERRUPT = """
    import os, signal, sys, threading, time
    import numpy as np
    import rayvis

    scene = rayvis.load_scene(sys.argv[1])
    call = sys.argv[2]
    x, _ = scene.sample(20_000, seed=1, threads=1)
    def work(rows):
        if call == "sample_rows":
            scene.sample_rows(0, rows, backend="brute", threads=1)
        else:
            copies = np.tile(x, (rows // len(x), 1))
            scene.occluded(copies[:, :3], copies[:, 3:], backend="brute", threads=1)
    begin = time.monotonic()
    work(20_000)
    per_row = (time.monotonic() - begin) / 20_000
    rows = 20_000 * max(1, int(12.0 / (per_row * 20_000)))   # about 12 s of work
    sent = []
    def interrupt():
        time.sleep(1.0)
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)
    threading.Thread(target=interrupt).start()
    begin = time.monotonic()
    try:
        work(rows)
        print("finished", time.monotonic() - begin)
    except KeyboardInterrupt:
        print("interrupted", time.monotonic() - sent[0], rows * per_row)
"""


@pytest.mark.parametrize("call", ["sample_rows", "occluded"])
def test_ctrl_c_interrupts_a_long_call_within_a_chunk(call):
    # A call of about 12 s on one thread, SIGINT after 1 s: KeyboardInterrupt must
    # come within a chunk (16 blocks of 4096 rays on one thread: well under 2 s),
    # not when the call would have returned.
    words = run_script(INTERRUPT, str(BUNNY), call).split()
    assert words[0] == "interrupted", words
    latency, full = float(words[1]), float(words[2])
    assert full > 6.0 and latency < 2.0, (latency, full)


FORK = """
    import os, sys, threading, time
    import numpy as np
    import rayvis

    # Calls of many 4096-row blocks, so that they use the thread pool (one block
    # runs on the calling thread alone).
    scene = rayvis.load_scene(sys.argv[1])
    expected_x, expected_y = scene.sample(40_000, seed=1)    # the global pool and Embree are up
    scene.occluded(expected_x[:, :3], expected_x[:, 3:], backend="bvh")
    busy = threading.Thread(target=lambda: scene.sample_rows(0, 4_000_000, seed=2))
    busy.start()
    time.sleep(0.5)                                           # the call is in flight
    pid = os.fork()
    if pid == 0:
        try:
            x, y = scene.sample(40_000, seed=1)
            same = np.array_equal(x, expected_x) and np.array_equal(y, expected_y)
            bvh = np.array_equal(scene.occluded(x[:, :3], x[:, 3:], backend="bvh"), y == 1)
            other = rayvis.load_scene(sys.argv[2])            # new back ends, built in the child
            hits = other.occluded(x[:, :3], x[:, 3:])
            hits_bvh = other.occluded(x[:, :3], x[:, 3:], backend="bvh")
            os.write(1, f"child {same} {bvh} {np.array_equal(hits, hits_bvh)}\\n".encode())
            os._exit(0)
        except BaseException as error:
            os.write(1, f"child error {error!r}\\n".encode())
            os._exit(3)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            print("exit", os.waitstatus_to_exitcode(status))
            break
        time.sleep(0.05)
    else:
        os.kill(pid, 9)
        os.waitpid(pid, 0)
        print("hung")
    busy.join()
"""


def test_a_fork_child_works_while_the_parent_has_a_call_in_flight():
    out = run_script(FORK, str(BUNNY), str(SPHERE))
    assert "hung" not in out, out
    assert "child True True True" in out and "exit 0" in out, out
