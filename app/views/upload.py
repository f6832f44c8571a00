"""A file upload over HTTP with a progress bar: the browser's side of :mod:`app.server.upload`.

A labelled native ``<input type=file>`` (named by its ``<label for>``, reachable from the
keyboard), a ``<progress>`` bar and a live status line. The chosen file is sent by the
browser itself (``XMLHttpRequest``, whose ``upload.onprogress`` moves the bar) as the body of
``POST url?session=ID&name=FILE``, never through the page's websocket. A file over ``limit``
is refused before it is sent; the server's answer (one sentence of plain text) is shown as
text, as is every other message (``textContent``: nothing here becomes markup). A 421 (the
upload reached another of the server's processes) is sent again, a few times.
"""

from __future__ import annotations

import param
from panel.custom import JSComponent

__all__ = ["UploadInput"]

_ESM = """
let serial = 0;
const RETRIES = 6;
function mb(n) { return (n / 1e6).toFixed(1) + " MB"; }
export function render({ model, el }) {
  const id = `upl-${++serial}-${Math.random().toString(36).slice(2, 8)}`;
  const box = document.createElement("div");
  box.className = "upl";
  const label = document.createElement("label");
  label.setAttribute("for", id);
  const input = document.createElement("input");
  input.id = id;
  input.type = "file";
  const bar = document.createElement("progress");
  bar.max = 100;
  bar.value = 0;
  bar.hidden = true;
  bar.setAttribute("aria-label", "upload progress");
  const out = document.createElement("output");
  out.setAttribute("for", id);
  out.setAttribute("role", "status");
  out.setAttribute("aria-live", "polite");
  function sync() {
    label.textContent = model.label;
    input.accept = model.accept;
    input.disabled = model.disabled || !model.session_id;
    if (!model.session_id) out.textContent = "Uploads need the page as the server serves it.";
  }
  function say(text) { out.textContent = text; }
  function send(file, attempt) {
    const q = new URLSearchParams({ session: model.session_id, name: file.name });
    const xhr = new XMLHttpRequest();
    xhr.open("POST", model.url + "?" + q.toString());
    xhr.setRequestHeader("Content-Type", "application/octet-stream");
    xhr.upload.onprogress = (e) => {
      if (!e.lengthComputable) return;
      const pct = Math.floor(100 * e.loaded / e.total);
      bar.value = pct;
      say(`Uploading ${file.name}: ${pct} % of ${mb(e.total)}.`);
    };
    xhr.onload = () => {
      if (xhr.status === 421 && attempt < RETRIES) { send(file, attempt + 1); return; }
      bar.value = xhr.status >= 200 && xhr.status < 300 ? 100 : 0;
      say(xhr.responseText || `The upload of ${file.name} failed (HTTP ${xhr.status}).`);
      model.uploads = model.uploads + 1;
      input.disabled = false;
    };
    xhr.onerror = () => {
      if (attempt < 2) { send(file, attempt + 1); return; }
      bar.value = 0;
      say(`The upload of ${file.name} failed: the connection to the server broke.`);
      input.disabled = false;
    };
    xhr.send(file);
  }
  input.addEventListener("change", () => {
    const file = input.files && input.files[0];
    if (!file) return;
    input.value = "";
    if (file.size > model.limit) {
      bar.hidden = true;
      say(`${file.name} has ${mb(file.size)}, over the upload limit of ${mb(model.limit)}: ` +
          `fit it with inscore fit-sensor instead.`);
      return;
    }
    bar.hidden = false;
    bar.value = 0;
    input.disabled = true;
    say(`Uploading ${file.name}: 0 % of ${mb(file.size)}.`);
    send(file, 0);
  });
  for (const p of ["label", "accept", "disabled", "session_id"]) model.on(p, sync);
  sync();
  box.append(label, input, bar, out);
  return box;
}
"""

_CSS = """
.upl { display: flex; flex-wrap: wrap; align-items: center; gap: 6px 10px; font-size: 14px; color: #222; }
.upl label { flex: 1 1 100%; }
.upl input[type=file] { max-width: 100%; font-size: 14px; }
.upl progress { flex: 1 1 160px; min-width: 120px; height: 14px; }
.upl output { flex: 1 1 100%; min-height: 1.3em; }
"""


class UploadInput(JSComponent):
    """The upload control: ``url`` (the endpoint's path), ``session_id`` (the page's Bokeh
    session; empty: uploads are off), ``limit`` (bytes), ``label``, ``accept``; ``uploads``
    counts the answers the browser got (tests wait on it)."""

    url = param.String("inscore-upload")
    session_id = param.String("")
    limit = param.Integer(30_000_000)
    label = param.String("file to upload")
    accept = param.String("")
    disabled = param.Boolean(False)
    uploads = param.Integer(0)

    _esm = _ESM
    _stylesheets = [_CSS]
