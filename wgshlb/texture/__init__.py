"""Texture images: decoding files, solid colors and arrays to RGBA8, and mip chains."""
