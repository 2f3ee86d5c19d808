"""``bag play``'s keyboard: single keys from a terminal, as rosbag2 takes them.

Space pauses and resumes, the Right arrow (or ``s``) sends the next message while paused,
the Up and Down arrows (or ``+`` and ``-``) change the rate by 10 % within
[:data:`MIN_RATE`, :data:`MAX_RATE`].
"""

from __future__ import annotations

import os
import select
import sys

#: The arrow keys' escape sequences on a terminal (ANSI, cursor keys in normal mode).
UP, DOWN, RIGHT = "\x1b[A", "\x1b[B", "\x1b[C"
#: The range the Up and Down keys keep the rate in.
MIN_RATE, MAX_RATE = 0.01, 100.0


def split_keys(text: str) -> list[str]:
    """The keys in what a terminal sent: single characters, arrow keys as one key each.

    >>> split_keys(" " + UP + DOWN + "s") == [" ", UP, DOWN, "s"]
    True
    """
    keys, i = [], 0
    while i < len(text):
        if text.startswith("\x1b[", i) and i + 2 < len(text):
            keys.append(text[i:i + 3])
            i += 3
        else:
            keys.append(text[i])
            i += 1
    return keys


class Keyboard:
    """Single keys from a terminal's stdin (cbreak mode, restored on close); inert otherwise."""

    def __init__(self, enabled: bool):
        self.fd, self.saved = None, None
        if not enabled or not sys.stdin.isatty():
            return
        import termios
        import tty

        self.fd = sys.stdin.fileno()
        self.saved = termios.tcgetattr(self.fd)
        tty.setcbreak(self.fd)

    @property
    def active(self) -> bool:
        return self.fd is not None

    def keys(self) -> str:
        """The keys pressed since the last call (never blocks)."""
        if self.fd is None or not select.select([self.fd], [], [], 0)[0]:
            return ""
        return os.read(self.fd, 64).decode(errors="replace")

    def close(self) -> None:
        if self.fd is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)
            self.fd = None
