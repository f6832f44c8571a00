"""One session's page: the :class:`~app.page.dashboard.Dashboard` and what it is made of.

- :mod:`~app.page.dashboard`: the session's parts put together, its runs and drawing;
  :func:`create_app`;
- :mod:`~app.page.state`: the session's values, in one place, with their one writer;
- :mod:`~app.page.controls` (``controls.js``, its browser side) and :mod:`~app.page.grades`:
  the sidebar and the validation of every value;
- :mod:`~app.page.urlstate` and :mod:`~app.page.links`: the URL query in and out;
- :mod:`~app.page.results`: one engine run and the series its tabs draw;
- :mod:`~app.page.tabs`: the session's tabs, the page's half of the tab protocol (:mod:`app.views`);
- :mod:`~app.page.layout` and :mod:`~app.page.lazymath`: where everything sits, and MathJax
  only for the tabs of equations.

The top layer of :mod:`app`: it imports :mod:`app.views` (the tabs, their texts),
:mod:`app.figures` and :mod:`app.server`; none of them imports it.
"""
