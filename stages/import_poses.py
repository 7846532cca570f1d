"""Stage import_poses: a pose-level dataset -> scenes, trajectories, index (not in the default DAG).

Reads `import_poses.source` (relative to the project root, whatever the working directory) in
`import_poses.format` (`pose_level` or `assembly`) and writes the same artifacts as fit_poses,
plus `reports/import_poses.json` (every excluded demo with its reason, padding, dropped objects).
"""

from __future__ import annotations

from pathlib import Path

from schemas.params.base import PathsParams
from schemas.params.importer import ImportPosesParams
from tptraj import io
from tptraj.data import DemoSet
from tptraj.importers import read_dataset


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    params = io.load_params("import_poses", ImportPosesParams)
    result = read_dataset(params, start=Path.cwd())
    out = Path(paths.demos)
    # through DemoSet: the rules across the three tables are checked before anything is written
    DemoSet(result.index, result.scenes, result.trajectories).write(out)
    io.write_json(result.report, Path(paths.reports) / "import_poses.json")
    print(
        f"import_poses: {result.report['n_demos']} demos from {result.report['source']} "
        f"({len(result.report['excluded'])} excluded, see {paths.reports}/import_poses.json)"
    )
    if "length_unit_warning" in result.report:
        print(f"import_poses: warning: {result.report['length_unit_warning']}")


if __name__ == "__main__":
    main()
