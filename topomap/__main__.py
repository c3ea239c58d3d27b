"""``python -m topomap``: the command line."""

from topomap.cli import console_main

if __name__ == "__main__":
    console_main()
