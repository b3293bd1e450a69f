"""bench/progress.py: the progress line of the bench scripts that run for minutes
(soak_walking.py, round_trip.py, aarch64.py).

On a terminal (stderr a TTY) one line on stderr, redrawn in place with `\\r` at most 10 times a
second, its elapsed time ticking on its own; elsewhere (CI logs, pipes, files) nothing at all.
`say` prints a result line on stdout with the progress line cleared first and redrawn after, so
the two do not mix when both go to the same terminal."""

import contextlib
import sys
import threading
import time

REFRESH_S = 0.1


class Progress:
    """`label done/total what (elapsed)` on stderr while it is a terminal; a context manager
    that clears the line at the end."""

    def __init__(self, label, total, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.on = self.stream.isatty()
        self.label, self.total, self.done, self.what = label, total, 0, ""
        self.start = time.monotonic()
        self.lock = threading.Lock()
        self.shown = False
        self.last = None
        self.paused = False
        self.stop = threading.Event()
        self.ticker = None
        if self.on:
            self.ticker = threading.Thread(target=self._tick, daemon=True)
            self.ticker.start()

    def text(self):
        """The line as drawn (also without a terminal, for the tests)."""
        elapsed = time.monotonic() - self.start
        what = f" {self.what}" if self.what else ""
        return f"{self.label} {self.done}/{self.total}{what} ({elapsed:.0f} s)"

    def update(self, done=None, what=None):
        """Sets the count done and what runs now; the line shows them at the next redraw."""
        with self.lock:
            if done is not None:
                self.done = done
            if what is not None:
                self.what = what

    def say(self, line):
        """Prints `line` on stdout, above the progress line."""
        with self.lock:
            self._clear()
            print(line, flush=True)
            self._draw()

    @contextlib.contextmanager
    def quiet(self):
        """No line while a child writes to the terminal itself (cargo's output)."""
        with self.lock:
            self._clear()
            self.paused = True
        try:
            yield
        finally:
            with self.lock:
                self.paused = False

    def _draw(self):
        if self.on and not self.paused:
            text = self.text()
            if self.shown and text == self.last:
                return
            self.stream.write("\r" + text + "\x1b[K")
            self.stream.flush()
            self.shown, self.last = True, text

    def _clear(self):
        if self.on and self.shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self.shown = False

    def _tick(self):
        while not self.stop.wait(REFRESH_S):
            with self.lock:
                self._draw()

    def close(self):
        """Stops the redraws and clears the line."""
        self.stop.set()
        if self.ticker is not None:
            self.ticker.join()
        with self.lock:
            self._clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
