"""The typer application object shared by the command modules."""

import typer

app = typer.Typer(
    name="rtdepth",
    help="Real-time monocular metric depth: synthesise data, train, evaluate, predict, export, compress, search.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)
