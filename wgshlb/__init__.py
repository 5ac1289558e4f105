"""wgshlb: programmable materials (.shlb shaders) rendered with wgpu."""

__version__ = "0.1.0"
