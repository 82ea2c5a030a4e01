"""``python -m flexrun`` runs the command line."""

from flexrun.cli import main

if __name__ == "__main__":
    main(prog_name="flexrun")
