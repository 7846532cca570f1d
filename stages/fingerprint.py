"""Stage fingerprint: per stage command, the md5 of every first-party source file it runs.

    python -m stages.fingerprint OUT_DIR TARGET [TARGET ...]

A TARGET is a module run with `python -m` (`stages.filter`) or a script beside the working
directory (`score.py`); `stages.train` stands for one command per registered model and per
entry of params `models` in `./params.yaml` (an entry may configure a model under another
name, `class: <model>`: its JSON covers that model's code). For each
command, writes `OUT_DIR/<name>.json` (`tptraj.codedeps.fingerprint_commands` names them:
`stages.filter.json`, `score.py.json`, `stages.train-tpgmm.json`):
`{"command": ..., "files": {path relative to the working directory: md5}}`, the files being
`tptraj.codedeps.code_closure` of the command. A stage that depends on that JSON instead of
listing the files reruns exactly when one of them changes; the fingerprint stage itself
depends on the source folders, and its rerun (a few seconds) rewrites only the JSONs whose
closure changed, so DVC reruns only their stages.

The closure is of the code this Python imports. Where that is not the project's own (the
environment is installed from another checkout, and `python -m` in a sub-folder such as the
benchmark's finds it there), a file that differs from the project's copy is an error: the
stages would run that other code, and an edit here would rerun nothing.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from tptraj import io
from tptraj.codedeps import (
    PROJECT_ROOT,
    code_closure,
    fingerprint,
    fingerprint_commands,
    foreign_code,
)
from tptraj.importers import project_root
from tptraj.models.registry import classes_of

PARAMS = Path("params.yaml")


def main(argv: list[str]) -> None:
    if len(argv) < 2:
        raise SystemExit("usage: python -m stages.fingerprint OUT_DIR TARGET [TARGET ...]")
    out_dir, targets = Path(argv[0]), argv[1:]
    cwd = Path.cwd()
    try:
        project: Path | None = project_root(cwd)
    except FileNotFoundError:
        project = None
    models = io.read_params_file(PARAMS).get("models") if PARAMS.exists() else None
    classes = classes_of(models, str(PARAMS))
    for target in targets:
        if not re.fullmatch(r"[A-Za-z0-9_.]+", target):
            raise SystemExit(
                f"stages.fingerprint: TARGET must be a module or a script name beside the "
                f"working directory (letters, digits, '_', '.'), got {target!r}"
            )
        for name, command in fingerprint_commands(target, classes).items():
            closure = code_closure(command, cwd, model_classes=classes)
            foreign = foreign_code(closure, project) if project else []
            if foreign:
                raise SystemExit(
                    f"stages.fingerprint: {command!r} imports {foreign[0]}, which differs from "
                    f"(or is missing in) this project {project}: this Python runs the code of "
                    f"another checkout ({PROJECT_ROOT}); install this one (`make run` creates "
                    "its .venv, or `pip install -e .` here) or use its .venv"
                )
            files = fingerprint(closure, cwd)
            io.write_json({"command": command, "files": files}, out_dir / f"{name}.json")
            print(f"fingerprint: {name}: {len(files)} files")


if __name__ == "__main__":
    main(sys.argv[1:])
