"""A local HTTP server on 127.0.0.1 serving a bounded WAV stream, as a phone's IP-webcam app does (no tests)."""

from __future__ import annotations

import struct
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np


class WavStreamServer:
    """Serves ``samples`` (float32 mono or (n, ch)) at ``/audio.wav`` with an open-ended header, paced at
    ``speed`` x real time, then closes the connection (the stream is bounded and stops by itself)."""

    def __init__(self, samples: np.ndarray, samplerate: int, speed: float = 4.0, chunk_frames: int = 800):
        x = np.asarray(samples, dtype=np.float32)
        self.pcm = (np.clip(x if x.ndim == 2 else x[:, None], -1, 1) * 32767).astype("<i2")
        self.samplerate, self.speed, self.chunk = samplerate, speed, chunk_frames
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a):  # quiet
                pass

            def do_GET(self):
                if self.path != "/audio.wav":
                    self.send_error(404)
                    return
                ch = outer.pcm.shape[1]
                self.send_response(200)
                self.send_header("Content-Type", "audio/wav")
                self.end_headers()
                fmt = struct.pack("<HHIIHH", 1, ch, outer.samplerate, outer.samplerate * 2 * ch, 2 * ch, 16)
                self.wfile.write(b"RIFF" + struct.pack("<I", 0xFFFFFFFF) + b"WAVE" + b"LIST" +
                                 struct.pack("<I", 4) + b"INFO" + b"fmt " + struct.pack("<I", 16) + fmt +
                                 b"data" + struct.pack("<I", 0xFFFFFFFF))
                period = outer.chunk / outer.samplerate / outer.speed
                for i in range(0, len(outer.pcm), outer.chunk):
                    self.wfile.write(outer.pcm[i:i + outer.chunk].tobytes())
                    self.wfile.flush()
                    time.sleep(period)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/audio.wav"
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> "WavStreamServer":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
