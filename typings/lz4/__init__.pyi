# Minimal stubs for python-lz4 (no type information of its own): only what scan_nodes uses.
