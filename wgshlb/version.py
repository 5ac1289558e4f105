"""The package's version, in a module of its own at the bottom of the layers: the parse
cache keys entries by it, and the package root, which re-exports it, imports the rooms
above (wgshlb/__init__.py), so a module below must not import the root for it."""

__version__ = "0.1.0"
