"""What a GLSL target tells the .shlb checker, as plain data.

The language knows GLSL's own rules (keywords, the `gl_` prefix, `__`) and its own
`wgshlb_` prefix. The names a target's templates declare in the scope of the user's code
(the camera and lights blocks, `gPosition`, `lightVector`...) come from the target
(`wgshlb.glsl.targets`), which builds these rules from its templates: the language never
reads a template.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass


@dataclass(frozen=True)
class LanguageRules:
    """Names a property or function may not take, beyond GLSL's and wgshlb's own."""

    reserved_names: frozenset[str] = frozenset()
    reserved_by: str = "the shader template"  # ends "'x' is declared by ..."

    @property
    def fingerprint(self) -> str:
        """A digest of the rules: part of the parse cache's key, since a result checked
        under other rules may be wrong under these."""
        text = "\n".join([self.reserved_by, *sorted(self.reserved_names)])
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


# The language alone: no template's names. Checking for a target passes its rules.
NO_TARGET = LanguageRules()
