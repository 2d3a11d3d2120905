"""The CLI's subcommands, one module each; registered in `lasermap_cli.cli.COMMANDS`."""
