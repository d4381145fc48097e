"""A study's analysis outputs written as a set: into a hidden temporary folder beside them, then
moved into place together, so that a failed analysis (a bad value, a full disk, an interrupt)
leaves the previous outputs exactly as they were.

    with Staging(study_dir) as stage:
        (stage.dir / "summary.csv").write_text(...)
        F.save(fig, stage.dir / "figures", ...)
        ...
    # here every file under stage.dir has replaced its namesake under study_dir

`stage.dir` is `<study>/.analysis-<random>/` (hidden: not a study, not a run file; on the study's
file system, so that moving is a rename). On leaving the block normally, `commit` moves every
file of the stage to the same relative path under the study folder: an existing file is first
moved aside into a second hidden folder, and if any move fails the moved files go back and the
set aside ones are restored, then the error is raised. On an exception (or KeyboardInterrupt)
the stage is removed and nothing under the study folder changes. Files of the study folder that
the analysis did not write this time (e.g. figures in another format) are left alone.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

PREFIX = ".analysis-"


class Staging:
    def __init__(self, final: str | os.PathLike):
        self.final = Path(final)
        self.dir = Path(tempfile.mkdtemp(prefix=PREFIX, dir=self.final))

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False

    def final_path(self, p: str | os.PathLike) -> Path:
        """The place a staged path goes to (other paths unchanged)."""
        p = Path(p)
        try:
            return self.final / p.relative_to(self.dir)
        except ValueError:
            return p

    def final_paths(self, paths) -> list[Path]:
        return [self.final_path(p) for p in paths]

    def discard(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)

    def staged_files(self) -> list[Path]:
        """The staged files, relative to the stage, sorted (reports last: a reader that sees
        the new REPORT.md sees the figures and tables it names)."""
        files = [p.relative_to(self.dir) for p in self.dir.rglob("*")
                 if p.is_file() or p.is_symlink()]
        return sorted(files, key=lambda r: (r.name.startswith("REPORT"), r.as_posix()))

    def commit(self) -> None:
        """Move every staged file into place; on failure restore the previous files and raise."""
        aside = None
        moved: list[Path] = []  # relative paths now in place
        kept: list[Path] = []  # relative paths whose previous file is in `aside`
        made: list[Path] = []  # folders created under final
        try:
            aside = Path(tempfile.mkdtemp(prefix=PREFIX + "old-", dir=self.final))
            for rel in self.staged_files():
                target = self.final / rel
                for d in reversed(rel.parents[:-1]):  # the folders above, outermost first
                    if not (self.final / d).is_dir():
                        (self.final / d).mkdir()
                        made.append(self.final / d)
                if target.exists() or target.is_symlink():
                    (aside / rel).parent.mkdir(parents=True, exist_ok=True)
                    os.rename(target, aside / rel)
                    kept.append(rel)
                os.rename(self.dir / rel, target)
                moved.append(rel)
        except BaseException:
            for rel in reversed(moved):
                try:
                    os.rename(self.final / rel, self.dir / rel)
                except OSError:
                    pass
            for rel in reversed(kept):
                try:
                    os.rename(aside / rel, self.final / rel)
                except OSError:
                    pass
            for d in reversed(made):
                try:
                    d.rmdir()
                except OSError:
                    pass
            raise
        finally:
            self.discard()
            if aside is not None:
                shutil.rmtree(aside, ignore_errors=True)


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write one text file atomically (a hidden temporary file beside it, then a rename)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def error_text(exc: OSError) -> str:
    """One line on an OSError: what went wrong and the file, named by its place in the study
    folder when it was a staged file."""
    what = exc.strerror or str(exc) or type(exc).__name__
    if not exc.filename:
        return what
    parts = Path(os.fsdecode(exc.filename)).parts
    at = [i for i, p in enumerate(parts) if p.startswith(PREFIX)]
    if at and at[-1] + 1 < len(parts):
        return f"{what}: {Path(*parts[at[-1] + 1:])}"
    return f"{what}: {os.fsdecode(exc.filename)}"
