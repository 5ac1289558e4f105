"""The Session package: the live state of a scene an editor, the command line or a script
edits (session.py, over rendering.py, which draws it, over live.py), its undo history
(history.py, records.py) and shader hot reload (reload.py); see the README, "The
Session"."""

from wgshlb.session.live import ActorRef, NoSuchIndex, SessionError
from wgshlb.session.reload import ReloadResult
from wgshlb.session.session import Session

__all__ = ["ActorRef", "NoSuchIndex", "ReloadResult", "Session", "SessionError"]
