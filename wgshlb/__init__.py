"""wgshlb: programmable materials (.shlb shaders) rendered with wgpu.

The public surface (README, "The Session"):

    import wgshlb

    with wgshlb.open("assets/scenes/demo.toml") as session:
        image = session.render(size=(480, 200))
        image.save("demo.png")

`open` returns a Session; `Session.render` a RenderedImage. The rest is imported on first
use, so that `import wgshlb` (and `python -m wgshlb`) loads neither numpy nor wgpu.
"""

__all__ = ["DiagnosticError", "Material", "MaterialValueError", "MaterialValuesError",
           "RenderedImage", "Session", "SessionError", "__version__", "open"]


def __getattr__(name: str) -> object:
    """The public names, imported when first asked for: at start-up nothing is."""
    if name == "__version__":
        from wgshlb.version import __version__

        return __version__
    if name == "open":
        from wgshlb.api import open

        return open
    if name in ("Session", "SessionError"):
        from wgshlb import session

        return getattr(session, name)
    if name == "RenderedImage":
        from wgshlb.render.image import RenderedImage

        return RenderedImage
    if name in ("Material", "MaterialValueError", "MaterialValuesError"):
        from wgshlb import material

        return getattr(material, name)
    if name == "DiagnosticError":
        from wgshlb.diagnostics import DiagnosticError

        return DiagnosticError
    raise AttributeError(f"module 'wgshlb' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
