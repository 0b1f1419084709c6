"""The ``tetracmm`` command line: thin wrappers, no numerics of their own."""
