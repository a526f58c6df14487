"""Test package (packages let test modules share basenames across folders)."""
