"""Build the project's plant FMUs from their C sources in ``fmus/src``.

Each model folder holds a ``modelDescription.xml`` (listing its source files for both
interfaces) and a ``model.c`` with the equations; ``fmus/src/core`` holds the FMI 2.0
API implemented once. A source FMU is assembled in a scratch folder and compiled with
FMPy's own source-FMU build (``fmpy.build.build_platform_binary``, CMake + the C
compiler), then zipped to ``fmus/<Model>.fmu``. A build is skipped when the FMU exists
and the hash of its sources is unchanged.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from corpet_cosim.errors import CorpetError

log = logging.getLogger(__name__)

#: Where the repository keeps FMU sources, relative to the project root.
SOURCE_DIR = Path("fmus") / "src"
CORE = "core"


class FmuBuildError(CorpetError):
    """Compiling a project FMU failed."""

    exit_code = 1


@dataclass(frozen=True)
class BuildResult:
    model: str
    fmu: Path
    rebuilt: bool


def project_root() -> Path:
    """The folder that holds ``fmus/src`` (the repository checkout)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / SOURCE_DIR / CORE).is_dir():
            return parent
    raise FmuBuildError("cannot find fmus/src: `corpet fmu build` works from a source checkout")


def models(root: Path | None = None) -> list[str]:
    """Names of the models with sources in ``fmus/src``."""
    src = (root or project_root()) / SOURCE_DIR
    return sorted(p.name for p in src.iterdir() if (p / "modelDescription.xml").is_file())


def _source_files(root: Path, model: str) -> list[Path]:
    src = root / SOURCE_DIR
    return sorted((src / CORE).glob("*")) + sorted((src / model).glob("*"))


def source_hash(root: Path, model: str) -> str:
    digest = hashlib.sha256()
    for path in _source_files(root, model):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _stamp_path(root: Path, model: str) -> Path:
    return root / "fmus" / ".build" / f"{model}.sha256"


@contextlib.contextmanager
def _redirect_output(path: Path) -> Iterator[None]:
    """Send this process's stdout/stderr file descriptors (and so CMake's) to a file."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with path.open("wb") as fh:
        os.dup2(fh.fileno(), 1)
        os.dup2(fh.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


def build_model(model: str, root: Path | None = None, force: bool = False) -> BuildResult:
    """Build one FMU if its sources changed (or it is missing); return where it is."""
    from fmpy.build import build_platform_binary

    root = root or project_root()
    target = root / "fmus" / f"{model}.fmu"
    stamp = _stamp_path(root, model)
    digest = source_hash(root, model)
    if not force and target.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
        return BuildResult(model, target, rebuilt=False)
    with tempfile.TemporaryDirectory(prefix=f"corpet-build-{model}-") as tmp:
        unzipdir = Path(tmp) / "fmu"
        (unzipdir / "sources").mkdir(parents=True)
        for path in _source_files(root, model):
            dest = unzipdir if path.name == "modelDescription.xml" else unzipdir / "sources"
            shutil.copy2(path, dest / path.name)
        build_dir = Path(tmp) / "cmake"
        build_dir.mkdir()
        log_path = Path(tmp) / "build.log"
        try:
            with _redirect_output(log_path):
                build_platform_binary(unzipdir, build_dir=build_dir)
        except (subprocess.CalledProcessError, OSError) as exc:
            tail = log_path.read_text(errors="replace")[-2000:] if log_path.exists() else ""
            raise FmuBuildError(
                f"compiling {model} failed ({exc}); CMake and a C compiler are needed. Build log:\n{tail}"
            ) from exc
        except Exception as exc:  # FMPy's ValidationError for a bad modelDescription.xml
            raise FmuBuildError(f"the sources of {model} are invalid: {exc}") from exc
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(".fmu.part")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(unzipdir.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(unzipdir).as_posix())
        partial.replace(target)
    stamp.parent.mkdir(parents=True, exist_ok=True)
    stamp.write_text(digest + "\n")
    log.info("built %s", target)
    return BuildResult(model, target, rebuilt=True)


def build_all(root: Path | None = None, force: bool = False) -> list[BuildResult]:
    root = root or project_root()
    return [build_model(m, root, force) for m in models(root)]
