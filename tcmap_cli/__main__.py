"""``python -m tcmap_cli`` runs the ``tcmap`` command line."""

from tcmap_cli.cli.main import main

if __name__ == "__main__":
    main()
