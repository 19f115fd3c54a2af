"""``python -m btuf_cli`` and the ``btuf`` console script."""

import gc
import os
import sys


def main() -> None:
    """Run the command line. Ctrl-C at any moment of btuf's own code, loading and exiting
    included, ends in exit 130 and one line: an uncaught KeyboardInterrupt would make
    Python end the process by the signal itself. (Before this function runs, during the
    interpreter's own start-up, a Ctrl-C is still Python's to report.)"""
    try:
        # A one-shot command makes few reference cycles; collecting them while Typer and btuf
        # import costs 5-10 ms a start. `btuf run`, which runs long, turns collection back on.
        gc.disable()
        from btuf_cli.pictures import ahead

        try:
            ahead.begin(sys.argv[1:])  # `btuf render TREE -o FILE`: dot starts on it now
            from btuf_cli.cli import run  # imported here, so Ctrl-C while loading is clean too

            code = run()
        finally:
            ahead.cancel()
        _exit(code)
    except KeyboardInterrupt:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut the exit short
        print("btuf: interrupted", file=sys.stderr)
        _exit(130)


def _exit(code: int) -> None:
    """Exit, skipping the interpreter's teardown (freeing every module: 10-20 ms) when
    only btuf's own code ran. Plugins may leave threads, child processes, atexit work or
    unflushed files behind, so once their code was loaded the exit is the normal one."""
    plugins = sys.modules.get("btuf_cli.plugins.registry")
    threading = sys.modules.get("threading")
    if (plugins is not None and plugins.plugin_code_ran) or (threading and threading.active_count() > 1):
        sys.exit(code)
    try:
        sys.stdout.flush()
    except (BrokenPipeError, ValueError):  # the reader went away (`btuf show T | head -1`)
        code = code or 1
    try:
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(code)


if __name__ == "__main__":
    main()
