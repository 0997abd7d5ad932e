"""Make PyPI's x86_64 PyTorch wheel import and run on the CPU without its CUDA
libraries (scripts/torch-env installs the wheel with `--no-deps`).

The wheel's shared libraries name about a dozen CUDA libraries as DT_NEEDED
(cuBLAS, cuDNN, NCCL, ...), which PyPI ships as ~2.5 GB of separate packages.
None of them is called on the CPU paths; the dynamic loader only needs them to
exist and to define every symbol the wheel uses (Python loads extension modules
with RTLD_NOW). This script finds each needed library that is not installed,
and each undefined symbol that no installed library defines, and builds one stub
library defining all of them, with the version nodes the wheel asks for
(`cublasCreate_v2@libcublas.so.13`, ...). Every stub function returns 999, an
error status in the CUDA libraries' conventions, so a CUDA call fails instead of
pretending to succeed; the real CUDA runtime (`libcudart`, 2 MB, from the
requirements) answers `torch.cuda.is_available()` with False, as on any machine
without a GPU. The stub is installed as torch/lib/librayvis_cuda_stub.so, with a
symbolic link named after each missing library.

Usage: python cuda_stubs.py VENV   (prints what it stubbed; nothing to do when
every needed library is installed)
"""

from __future__ import annotations

import glob
import os
import re
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path
from typing import Dict, Iterable, List, Set, Tuple

STUB_NAME = "librayvis_cuda_stub.so"
# Version node of the stub's unversioned symbols (the wheel binds those by name).
UNVERSIONED_NODE = "RAYVIS_CUDA_STUB"


def readelf(*arguments: str) -> str:
    return subprocess.run(
        ["readelf", "-W", *arguments], capture_output=True, text=True, check=True
    ).stdout


class Elf:
    """The dynamic symbols, needed libraries and version needs of one file."""

    def __init__(self, path: Path):
        self.path = path
        self.defined: Set[str] = set()
        self.undefined: Dict[Tuple[str, str], str] = {}
        self.needed: List[str] = re.findall(r"\(NEEDED\)[^\[]*\[([^\]]+)\]", readelf("-d", str(path)))
        self.version_needs: Dict[str, Set[str]] = {}
        for line in readelf("--dyn-syms", str(path)).splitlines():
            parts = line.split()
            if len(parts) < 8 or not parts[0].rstrip(":").isdigit():
                continue
            kind, binding, section, name = parts[3], parts[4], parts[6], parts[7]
            base, _, version = name.partition("@")
            if not base:
                continue
            if section == "UND":
                if binding != "WEAK":
                    self.undefined.setdefault((base, version.lstrip("@")), kind)
            else:
                self.defined.add(base)
        file = None
        for line in readelf("-V", str(path)).splitlines():
            found = re.search(r"File: (\S+)", line)
            if found:
                file = found.group(1)
            found = re.search(r"Name: (\S+)", line)
            if found and file:
                self.version_needs.setdefault(file, set()).add(found.group(1))


def system_library_paths() -> Dict[str, str]:
    """Library name → path, from the dynamic loader's cache."""
    cache = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout
    paths = {}
    for name, path in re.findall(r"^\s*(\S+) \(libc6,x86-64[^)]*\) => (\S+)$", cache, re.M):
        paths.setdefault(name, path)
    return paths


def main(venv: Path) -> int:
    site = Path(
        subprocess.run(
            [str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()
    )
    torch_lib = site / "torch" / "lib"
    if not torch_lib.is_dir():
        print(f"cuda_stubs: no torch/lib under {site}", file=sys.stderr)
        return 1
    # A previous run's stub and links (a wheel holds no symbolic links).
    for stale in torch_lib.iterdir():
        if stale.name == STUB_NAME or (stale.is_symlink() and os.readlink(stale) == STUB_NAME):
            stale.unlink()
    wheel = [Elf(Path(p)) for p in sorted(glob.glob(str(torch_lib / "*.so*")) + glob.glob(str(site / "torch" / "_C*.so")))]
    # Where the loader finds each library: the wheel's own folder and the nvidia
    # packages' folders (its RPATH), then the system cache.
    found: Dict[str, str] = {}
    for folder in [torch_lib, *sorted(site.glob("nvidia/*/lib"))]:
        for library in folder.glob("*.so*"):
            found.setdefault(library.name, str(library))
    system = system_library_paths()
    needed = sorted({name for elf in wheel for name in elf.needed})
    missing = [name for name in needed if name not in found and name not in system]
    if not missing:
        print("cuda_stubs: every library the wheel needs is installed; nothing to stub")
        return 0
    # Every symbol some available object defines: the wheel, the libraries it
    # finds, and the interpreter (which defines the Python C API).
    available: Set[str] = set()
    for elf in wheel:
        available |= elf.defined
    resolvable = [found.get(name) or system[name] for name in needed if name not in missing]
    executable = os.path.realpath(sys.executable)
    for path in [*resolvable, executable, *glob.glob(os.path.join(sysconfig.get_config_var("LIBDIR") or "/nonexistent", "libpython3*.so*"))]:
        available |= Elf(Path(path)).defined
    stub_versions = {v for elf in wheel for name in missing for v in elf.version_needs.get(name, set())}
    symbols: Dict[Tuple[str, str], str] = {}
    for elf in wheel:
        for (name, version), kind in elf.undefined.items():
            if version in stub_versions or (not version and name not in available):
                symbols.setdefault((name, version), kind)
    build(torch_lib, symbols, stub_versions, missing)
    print(f"cuda_stubs: {len(symbols)} symbols of {len(missing)} libraries stubbed: {' '.join(missing)}")
    return 0


def build(torch_lib: Path, symbols: Dict[Tuple[str, str], str], versions: Iterable[str], missing: List[str]) -> None:
    """Compile the stub library and link each missing library's name to it."""
    nodes: Dict[str, List[str]] = {version: [] for version in versions}
    source = []
    for index, ((name, version), kind) in enumerate(sorted(symbols.items())):
        nodes.setdefault(version or UNVERSIONED_NODE, []).append(name)
        if kind == "OBJECT":
            source.append(f'char object_{index}[256] __asm__("{name}");')
        elif kind == "TLS":
            source.append(f'__thread char thread_local_{index}[256] __asm__("{name}");')
        else:
            source.append(f'int function_{index}(void) __asm__("{name}");')
            source.append(f"int function_{index}(void) {{ return 999; }}")
    script = []
    for version, names in sorted(nodes.items(), key=lambda item: item[0] == UNVERSIONED_NODE):
        script.append(f"{version} {{\n  global:\n" + "".join(f"    {n};\n" for n in sorted(names)))
        script.append("  local: *;\n};\n" if version == UNVERSIONED_NODE else "};\n")
    if UNVERSIONED_NODE not in nodes:
        script.append(f"{UNVERSIONED_NODE} {{\n  local: *;\n}};\n")
    with tempfile.TemporaryDirectory() as work:
        (Path(work) / "stub.c").write_text("\n".join(source) + "\n")
        (Path(work) / "stub.map").write_text("".join(script))
        subprocess.run(
            [
                os.environ.get("CC", "cc"), "-shared", "-fPIC", "-O1", "-o", str(torch_lib / STUB_NAME),
                str(Path(work) / "stub.c"), f"-Wl,--version-script={Path(work) / 'stub.map'}",
                f"-Wl,-soname,{STUB_NAME}",
            ],
            check=True,
        )
    for name in missing:
        (torch_lib / name).symlink_to(STUB_NAME)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(Path(sys.argv[1])))
