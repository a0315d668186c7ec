"""Command-line interface: ``mbcd --help``. The only layer that parses arguments or prints."""


def main() -> None:  # console_scripts entry point
    from .app import run

    run()
