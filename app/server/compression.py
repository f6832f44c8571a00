"""HTTP compression for the dashboard's server: Tornado's gzip, with static files compressed once.

Tornado's ``compress_response`` gzips every response on the fly. For the page (tens of kB)
that is cheap; the static JavaScript of a first visit (some MB: bokeh, panel, widgets, tables,
gl) would be compressed again for every visitor, a large share of the server's CPU when a
class opens the link at once. :class:`CachedGzip` therefore gzips a file under ``/static/``
once per process (level 9, the smallest), keeps it by path and ETag (the query is left out:
``?v=...`` or any other query names the same file, so no query makes the server compress it
again), and serves later visits from memory; everything else is gzipped as
``compress_response`` does. Once the kept files take :data:`CACHE_LIMIT`, a static file not kept
is sent uncompressed rather than compressed on the event loop for each request. The cache is
one of the process's caches in its memory budget (:mod:`inscore.caches`, name ``gzip``). The
long cache headers of the static files are untouched (``Cache-Control``, ``ETag``;
``Vary: Accept-Encoding`` is added).
"""

from __future__ import annotations

import gzip

from tornado.web import GZipContentEncoding

from inscore.caches import ByteLRU

from .internals import gzip_accepted, gzip_compressible

__all__ = ["CachedGzip", "STATIC_GZIP_LEVEL", "transforms"]

#: gzip level of a static file (compressed once per process, so the smallest is worth it).
STATIC_GZIP_LEVEL = 9
#: Bytes of compressed static files kept in memory per process (well above what the page's
#: static files take compressed, ~1.5 MB).
CACHE_LIMIT = 32 * 2**20
#: The compressed static files by (path, ETag).
_CACHE = ByteLRU(max_bytes=2 * CACHE_LIMIT, max_entries=4096, name="gzip")


class CachedGzip(GZipContentEncoding):
    """``GZipContentEncoding`` that compresses a static file once and then serves the bytes kept."""

    _cache = _CACHE

    def __init__(self, request) -> None:
        super().__init__(request)
        self._key: tuple[str, str] | None = None
        self._static = request.method == "GET" and "/static/" in request.path
        self._path = request.path or ""
        self._parts: list[bytes] | None = None
        self._served = False
        self._plain = False

    def transform_first_chunk(self, status_code, headers, chunk, finishing):
        """Serve a kept static file, start keeping a new one, or gzip as Tornado does."""
        ctype = str(headers.get("Content-Type", "")).split(";")[0]
        if not (self._static and gzip_accepted(self) and status_code == 200 and gzip_compressible(self, ctype)
                and "Content-Encoding" not in headers):
            return super().transform_first_chunk(status_code, headers, chunk, finishing)
        self._key = (self._path, str(headers.get("Etag", "")))
        headers["Vary"] = (headers["Vary"] + ", Accept-Encoding") if "Vary" in headers else "Accept-Encoding"
        kept = self._cache.get(self._key)
        if kept is None and self._cache.nbytes >= CACHE_LIMIT:  # full: sent as it is, no CPU spent
            self._plain = True
            return status_code, headers, chunk
        headers["Content-Encoding"] = "gzip"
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
        if self._plain:
            return chunk
        if self._parts is None:
            return super().transform_chunk(chunk, finishing)
        self._parts.append(chunk)
        if not finishing:
            return b""
        body = gzip.compress(b"".join(self._parts), STATIC_GZIP_LEVEL, mtime=0)
        self._parts = None
        self._cache.put(self._key, body, len(body))
        return body


def transforms() -> list[type]:
    """The ``transforms`` setting of the server's Tornado application (replaces the
    ``compress_response=True`` setting, whose single transform it extends)."""
    return [CachedGzip]
