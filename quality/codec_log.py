"""What native decoders say while they decode (libjpeg, libpng, libtiff, OpenCV), caught.

libjpeg and libpng print their warnings straight to the process's stderr ("Corrupt JPEG
data: 150 extraneous bytes before marker 0xd9", "libpng warning: ..."); they are the only
sign that a JPEG's entropy-coded data is damaged. `codec_messages()` points file descriptor
2 at a temporary file for the duration of one decode (under a lock: one decode at a time),
with OpenCV's own log at WARNING, and yields the list those lines end up in. Lines written
meanwhile by the rest of the process (this program's structured log lines, which start with
`{` or a date) are put back on stderr, not taken for the codec's.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import threading
from collections.abc import Iterator

MAX_CAPTURE_BYTES = 16 * 1024
MAX_MESSAGES = 8
_LOCK = threading.Lock()
_NOT_CODEC = re.compile(r"\{|\d{4}-\d\d-\d\d|\x1b\[")


@contextlib.contextmanager
def codec_messages() -> Iterator[list[str]]:
    """Catch what decoders print to stderr inside the block; the list fills when it ends."""
    import cv2

    messages: list[str] = []
    with _LOCK, tempfile.TemporaryFile() as sink:
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_WARNING)
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield messages
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            cv2.utils.logging.setLogLevel(level)
            sink.seek(0)
            text = sink.read(MAX_CAPTURE_BYTES).decode("utf-8", "replace")
            others: list[str] = []
            for line in text.splitlines():
                if line.strip():
                    (others if _NOT_CODEC.match(line) else messages).append(line.strip())
            if others:
                os.write(2, ("\n".join(others) + "\n").encode())
            del messages[MAX_MESSAGES:]
