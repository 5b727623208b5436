# Minimal stubs for llvmlite (no type information of its own): only what scan_nodes uses.
