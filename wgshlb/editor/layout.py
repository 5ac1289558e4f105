"""Where the editor's panels stand in the window, and the imgui calls that put a panel
there and remember where a widget was drawn. See README, "The editor"."""

from __future__ import annotations

from dataclasses import dataclass

from imgui_bundle import imgui

LEFT_WIDTH, RIGHT_WIDTH, BOTTOM_HEIGHT = 250, 360, 130  # the panels around the viewport
# The panels stay where the layout puts them (Godot's docks, without dragging them).
FIXED = (imgui.WindowFlags_.no_move | imgui.WindowFlags_.no_resize
         | imgui.WindowFlags_.no_collapse)

Rect = tuple[float, float, float, float]


@dataclass(frozen=True)
class Layout:
    """Where each panel is, for a window of `width` x `height` logical pixels."""

    width: float
    height: float
    top: float  # below the menu bar

    def rect(self, panel: str) -> Rect:
        """(x, y, w, h) of a panel: hierarchy and assets on the left, the inspector on the
        right, errors below the viewport."""
        middle = self.height - self.top
        center = self.width - LEFT_WIDTH - RIGHT_WIDTH
        return {
            "Hierarchy": (0, self.top, LEFT_WIDTH, middle * 0.55),
            "Assets": (0, self.top + middle * 0.55, LEFT_WIDTH, middle * 0.45),
            "Inspector": (self.width - RIGHT_WIDTH, self.top, RIGHT_WIDTH, middle),
            "Viewport": (LEFT_WIDTH, self.top, center, middle - BOTTOM_HEIGHT),
            "Errors": (LEFT_WIDTH, self.height - BOTTOM_HEIGHT, center, BOTTOM_HEIGHT),
        }[panel]


def place(x: float, y: float, w: float, h: float) -> None:
    imgui.set_next_window_pos((x, y))
    imgui.set_next_window_size((w, h))


def begin(name: str, layout: Layout, flags: int = 0) -> None:
    """Open the panel `name` where `layout` puts it."""
    place(*layout.rect(name))
    imgui.begin(name, None, FIXED | flags)


def mark(rects: dict[str, Rect], key: str) -> None:
    """Remember where the last widget was drawn (x0, y0, x1, y1), under `key`."""
    low, high = imgui.get_item_rect_min(), imgui.get_item_rect_max()
    rects[key] = (low.x, low.y, high.x, high.y)
