"""The results page's HTML: one static file, its data inline and its pictures beside it.

No server and no network: the page opens from disk (``file://``). Rows are rendered a page at
a time (``page_size``) and their pictures load lazily, so a split of thousands of images opens
as fast as one page. The view (sort, direction, filters, page) lives in the address's
fragment (``#sort=d_unk&dir=desc&cls=bolt``), so a link or a bookmark reopens it.

Hooks for tests and scripts: ``document.body.dataset.ready`` is ``"1"`` once rendered and
``dataset.shown`` the number of rows that pass the filters; ``window.picturesLoaded`` counts the
pictures loaded and ``window.picturesFailed`` lists those that did not.
"""

from __future__ import annotations

import html
from pathlib import Path

from .. import jsonio

__all__ = ["ASSETS", "render_page"]

ASSETS = Path(__file__).with_name("assets")  # page.css and page.js, inlined into every page

_TEMPLATE = r"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>__TITLE__</title>
<style>
__CSS__</style>
</head>
<body>
<h1 id="title"></h1>
<p class="legend"><span class="unk">unknown</span><span class="fu">false unknown</span><span class="cl">claimed
unknown (a known segment took it)</span> <span class="muted" id="about"></span></p>
<section id="summary"></section>
<div id="controls">
  <label>Sort <select id="sort"></select></label>
  <button id="dir" type="button"></button>
  <label>Held-out class <select id="cls"><option value="">any</option></select></label>
  <label><input type="checkbox" id="fu"> with false unknowns</label>
  <label><input type="checkbox" id="claimed"> with claimed unknowns</label>
  <label id="differ-box"><input type="checkbox" id="differ"> where the runs' unknown PQ differs</label>
  <label>Image <input id="q" type="search" placeholder="name contains" size="14"></label>
  <span id="count" class="m"></span>
  <button id="prev" type="button">&#9664; previous</button><span id="pageinfo" class="m"></span>
  <button id="next" type="button">next &#9654;</button>
</div>
<table id="rows"><thead><tr id="head"></tr></thead><tbody id="body"></tbody></table>
<script type="application/json" id="data">__DATA__</script>
<script>
__JS__</script>
</body>
</html>
"""


def render_page(data: dict) -> str:
    """The page's HTML for ``data`` (:func:`.data.page_rows` and :func:`.data.run_table`'s): ``title``,
    ``about``, ``runs`` (names), ``table``, ``rows`` (each with ``pictures``), ``classes``,
    ``has_input``, ``pictures_dir`` and ``page_size``; a row's ``size`` is its pictures' ``[h, w]``."""
    blob = jsonio.dumps(data, sort_keys=True).replace("</", "<\\/")
    page = _TEMPLATE.replace("__TITLE__", html.escape(data["title"]))
    for marker, asset in (("__CSS__", "page.css"), ("__JS__", "page.js")):
        page = page.replace(marker, (ASSETS / asset).read_text())
    return page.replace("__DATA__", blob)
