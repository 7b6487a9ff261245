"""``pinsert validate FILE...``: check tree and job files without running them."""

from __future__ import annotations

import argparse
from pathlib import Path

from pinsert.app.commands.base import EXIT_BAD_INPUT, EXIT_OK, Command, err
from pinsert.base import yamlio
from pinsert.base.errors import ConfigError


def is_job(path: Path) -> bool:
    """Whether a YAML file is a harness job (it has a ``job:`` key)."""
    data = yamlio.load(path)
    return isinstance(data, dict) and "job" in data


def _validate_job(path: Path) -> list[ConfigError]:
    """A job file: the job itself, then its tree with the inputs the job gives it."""
    from pinsert.app.jobs import load_job
    from pinsert.bt.loader import validate

    try:
        job = load_job(path)
    except ConfigError as exc:
        return list(exc.errors)
    return validate(job.tree, inputs=job.tree_inputs())


def check(path: Path) -> list[ConfigError]:
    """Every problem of one tree or job file (empty when fine); a file that cannot be read is one."""
    from pinsert.bt.loader import validate

    try:
        job = path.exists() and is_job(path)
    except ConfigError as exc:
        return list(exc.errors)
    return _validate_job(path) if job else validate(path)


def keys(path: Path) -> str:
    """The blackboard keys of a tree file (a job file: of its tree, with the job's inputs), as text."""
    from pinsert.bt.keys import key_table, render_keys

    if is_job(path):
        from pinsert.app.jobs import load_job

        job = load_job(path)
        return render_keys(key_table(job.tree, inputs=job.tree_inputs()))
    return render_keys(key_table(path))


def run(args: argparse.Namespace) -> int:
    """Check every file, each whatever the others hold; print every problem; exit status 2 if any."""
    bad = 0
    for f in args.files:
        errors = check(Path(f))
        if errors:
            bad += 1
            for e in errors:
                err(str(e))
        else:
            print(f"{f}: ok")
            if args.keys:
                print(keys(Path(f)), end="")
    return EXIT_BAD_INPUT if bad else EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="tree files, or job files (their tree is checked with the job's inputs)")
    p.add_argument("--keys", action="store_true",
                   help="also list every blackboard key with its type, the nodes that write it and those that read it")


COMMAND = Command(
    name="validate",
    help="check tree or job files without running them",
    description="Check tree or job files.",
    arguments=_arguments,
    run=run,
)
