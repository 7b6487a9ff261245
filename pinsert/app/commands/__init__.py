"""The commands of ``pinsert``, one module each.

A new command is a module here that defines ``COMMAND = Command(name, help, description,
arguments, run)`` (:class:`pinsert.app.commands.base.Command`), added to :data:`COMMANDS`;
``tests/test_cli.py`` fails when a module here is missing from the list.
"""

from pinsert.app.commands import export, graph, hal, import_, init, run, schema, show, skills, trials, validate, view
from pinsert.app.commands.base import Command

COMMANDS: tuple[Command, ...] = (
    validate.COMMAND,
    skills.COMMAND,
    run.COMMAND,
    show.COMMAND,
    graph.COMMAND,
    export.COMMAND,
    import_.COMMAND,
    schema.COMMAND,
    hal.COMMAND,
    trials.COMMAND,
    init.COMMAND,
    view.COMMAND,
)
"""Every command, in the order ``pinsert --help`` lists them."""
