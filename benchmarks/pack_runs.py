"""Copy finished run directories' raw data into a results folder, for committing.

Per run: `metrics.jsonl` gzipped (without a timestamp, so the same run packs to the
same bytes), and `test.json`, `config.toml`, `summary.json`, `rules.kfr`,
`learned.kfr` as they are. Checkpoints stay behind (replay buffers, megabytes each).

    python benchmarks/pack_runs.py DEST RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import argparse
import gzip
import shutil
from pathlib import Path

RAW_FILES = ("test.json", "config.toml", "summary.json", "rules.kfr", "learned.kfr")


def pack_run(source: Path, folder: Path) -> None:
    """Write `source`'s raw data into `folder` (created). A source that is itself
    packed (a committed raw copy) has its metrics.jsonl.gz copied as it is."""
    folder.mkdir(parents=True, exist_ok=True)
    if not (source / "metrics.jsonl").exists() and (source / "metrics.jsonl.gz").exists():
        shutil.copyfile(source / "metrics.jsonl.gz", folder / "metrics.jsonl.gz")
    else:
        with open(source / "metrics.jsonl", "rb") as plain, \
                open(folder / "metrics.jsonl.gz", "wb") as raw, \
                gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as packed:
            shutil.copyfileobj(plain, packed)
    for name in RAW_FILES:
        if (source / name).exists():
            shutil.copyfile(source / name, folder / name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dest", type=Path)
    parser.add_argument("runs", type=Path, nargs="+")
    args = parser.parse_args()
    for run in args.runs:
        pack_run(run, args.dest / run.name)
        print(args.dest / run.name)


if __name__ == "__main__":
    main()
