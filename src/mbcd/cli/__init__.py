"""Command-line interface (filled in below)."""


def main():  # pragma: no cover
    from .app import app

    app()
