"""`python -m lasermap_cli` runs the command-line tool."""

from lasermap_cli.cli import main

main()
