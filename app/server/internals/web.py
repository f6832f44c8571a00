"""Tornado's gzip transform: what :class:`app.server.compression.CachedGzip` reads of it. Part of
:mod:`app.server.internals`."""

from __future__ import annotations

from .base import InternalsChanged

__all__ = ["check", "gzip_accepted", "gzip_compressible"]


def gzip_accepted(transform) -> bool:
    """Whether the request of ``transform`` (a ``tornado.web.GZipContentEncoding``) accepts gzip.

    Internal: ``GZipContentEncoding._gzipping`` (set from the request's ``Accept-Encoding`` in
    its ``__init__``). Where it is gone: False (the response goes through Tornado's own
    transform, which compresses it as before, only not kept).
    """
    return getattr(transform, "_gzipping", None) is True


def gzip_compressible(transform, ctype: str) -> bool:
    """Whether Tornado's gzip transform compresses content type ``ctype``.

    Internal: ``GZipContentEncoding._compressible_type``. Where it is gone: False (as above).
    """
    method = getattr(transform, "_compressible_type", None)
    return bool(method(ctype)) if callable(method) else False


def check() -> None:
    """Raise :class:`InternalsChanged` if Tornado's gzip transform no longer has them."""
    import inspect

    from tornado.web import GZipContentEncoding

    if "self._gzipping =" not in inspect.getsource(GZipContentEncoding.__init__) or not callable(
            getattr(GZipContentEncoding, "_compressible_type", None)):
        raise InternalsChanged("tornado.web.GZipContentEncoding._gzipping / _compressible_type are gone")
