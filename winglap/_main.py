"""The ``winglap`` console entry: Ctrl-C is handled before anything heavy is imported."""
from winglap import signals


def main() -> int:
    signals.install()
    from winglap.cli import main as cli_main

    return cli_main()
