"""`python -m ens3_mj.reproduce`: the command (ens3_mj.reproduce.command) behind run_cli."""

from ..errors import run_cli
from .command import main

if __name__ == "__main__":
    run_cli(main)
