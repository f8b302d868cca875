"""The ``tire-start`` command line: thin adapters around the model core."""
