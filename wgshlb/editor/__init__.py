"""The editor: `wgshlb edit`, a window with an imgui inspector over the Session and the renderer."""
