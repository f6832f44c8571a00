"""HTTP compression for the dashboard's server: Tornado's gzip, with static files compressed once.

Tornado's ``compress_response`` gzips every response on the fly. For the page (tens of kB)
that is cheap; the static JavaScript of a first visit (some MB: bokeh, panel, widgets, tables,
gl) would be compressed again for every visitor, a large share of the server's CPU when a
class opens the link at once. :class:`CachedGzip` therefore gzips a file under ``/static/``
once per process (level 9, the smallest), keeps it by URL and ETag, and serves later visits
from memory; everything else is gzipped as ``compress_response`` does. The long cache headers
of the static files are untouched (``Cache-Control``, ``ETag``; ``Vary: Accept-Encoding`` is
added).
"""

from __future__ import annotations

import gzip
import threading

from tornado.web import GZipContentEncoding

__all__ = ["CachedGzip", "STATIC_GZIP_LEVEL", "transforms"]

#: gzip level of a static file (compressed once per process, so the smallest is worth it).
STATIC_GZIP_LEVEL = 9
#: Bytes of compressed static files kept in memory per process (well above what the page's
#: static files take compressed).
CACHE_LIMIT = 32 * 2**20


class CachedGzip(GZipContentEncoding):
    """``GZipContentEncoding`` that compresses a static file once and then serves the bytes kept."""

    _cache: dict[tuple[str, str], bytes] = {}
    _cache_bytes = 0
    _lock = threading.Lock()

    def __init__(self, request) -> None:
        super().__init__(request)
        self._key: tuple[str, str] | None = None
        self._static = request.method == "GET" and "/static/" in request.path
        self._uri = request.uri or ""
        self._parts: list[bytes] | None = None
        self._served = False

    def transform_first_chunk(self, status_code, headers, chunk, finishing):
        """Serve a kept static file, start keeping a new one, or gzip as Tornado does."""
        ctype = str(headers.get("Content-Type", "")).split(";")[0]
        if not (self._static and self._gzipping and status_code == 200 and self._compressible_type(ctype)
                and "Content-Encoding" not in headers):
            return super().transform_first_chunk(status_code, headers, chunk, finishing)
        self._key = (self._uri, str(headers.get("Etag", "")))
        headers["Vary"] = (headers["Vary"] + ", Accept-Encoding") if "Vary" in headers else "Accept-Encoding"
        headers["Content-Encoding"] = "gzip"
        kept = self._cache.get(self._key)
        if kept is not None:  # the whole body now; the handler's later chunks are dropped
            headers["Content-Length"] = str(len(kept))
            self._served = True
            return status_code, headers, kept
        headers.pop("Content-Length", None)  # chunked: the body comes compressed at the end
        self._parts = []
        return status_code, headers, self.transform_chunk(chunk, finishing)

    def transform_chunk(self, chunk: bytes, finishing: bool) -> bytes:
        """Drop (a kept file), collect and compress at the end (a new one), or gzip on the fly."""
        if self._served:
            return b""
        if self._parts is None:
            return super().transform_chunk(chunk, finishing)
        self._parts.append(chunk)
        if not finishing:
            return b""
        body = gzip.compress(b"".join(self._parts), STATIC_GZIP_LEVEL, mtime=0)
        self._parts = None
        with self._lock:
            if self._key not in self._cache and CachedGzip._cache_bytes + len(body) <= CACHE_LIMIT:
                self._cache[self._key] = body
                CachedGzip._cache_bytes += len(body)
        return body


def transforms() -> list[type]:
    """The ``transforms`` setting of the server's Tornado application (replaces the
    ``compress_response=True`` setting, whose single transform it extends)."""
    return [CachedGzip]
