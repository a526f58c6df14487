"""The ``tcmap`` command line: a thin click layer over the library."""
