"""Project-wide basics: errors, the plug-in registry, configuration and atomic file output.

Imports only the standard library and PyYAML, so every other package may depend on it.
"""
