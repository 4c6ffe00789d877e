"""The `idx` command of an installed wheel: runs the bundled binary (idx/bin/idx).

The binary finds the package's files from its own path. IDX_PYTHON tells it which interpreter has
this package (and, with the `export` extra, jax) for `idx export`.
"""

import os
import sys


def main():
    binary = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bin", "idx")
    if not os.access(binary, os.X_OK):
        sys.exit(f"idx: the bundled binary {binary} is missing or not executable; reinstall the wheel")
    os.environ.setdefault("IDX_PYTHON", sys.executable)
    os.execv(binary, [binary, *sys.argv[1:]])


if __name__ == "__main__":
    main()
