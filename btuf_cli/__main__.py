"""``python -m btuf_cli`` and the ``btuf`` console script."""

import sys


def main() -> None:
    try:
        from .cli import main as run  # imported here, so Ctrl-C while loading is clean too
    except KeyboardInterrupt:
        print("btuf: interrupted", file=sys.stderr)
        sys.exit(130)
    run()


if __name__ == "__main__":
    main()
